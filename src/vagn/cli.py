"""The `vagn` command line: one thin command per stage, each calling one public function.

User errors (`VagnError`) print one line and exit with code 2; no traceback.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from vagn.config import Config
from vagn.errors import VagnError

app = typer.Typer(
    name="vagn",
    help="Visually adaptive geometric navigation: learn move_base planner parameters per "
    "visual context from one ROS demonstration.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
err_console = Console(stderr=True)
out_console = Console()

ConfigOpt = Annotated[
    Optional[Path],  # noqa: UP045 - typer reads the annotation at runtime
    typer.Option("--config", "-c", help="config YAML (default: configs/jackal.yaml)"),
]


def _parse_size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise VagnError(
            f"--image-size must look like 96x120 (height x width), got '{text}'"
        ) from None
    return h, w


@app.command()
def ingest(
    bags: Annotated[
        list[Path], typer.Argument(help="ROS1 .bag files, ROS2 bag directories or .mcap files")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="demo directory to write")],
    config: ConfigOpt = None,
    rate: Annotated[
        float | None, typer.Option("--rate", help="step rate in Hz (default: one step per scan)")
    ] = None,
    image_size: Annotated[
        str | None, typer.Option("--image-size", help="stored image size HxW, e.g. 96x120")
    ] = None,
    scan_topic: Annotated[Optional[str], typer.Option("--scan-topic")] = None,  # noqa: UP045
    image_topic: Annotated[Optional[str], typer.Option("--image-topic")] = None,  # noqa: UP045
    cmd_topic: Annotated[
        str | None, typer.Option("--cmd-topic", help="the human's (teleop) command")
    ] = None,
    odom_topic: Annotated[Optional[str], typer.Option("--odom-topic")] = None,  # noqa: UP045
    plan_topic: Annotated[Optional[str], typer.Option("--plan-topic")] = None,  # noqa: UP045
    planner_cmd_topic: Annotated[
        str | None, typer.Option("--planner-cmd-topic", help="move_base's own command")
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="replace an existing demo directory")
    ] = False,
) -> None:
    """Read bags into a synchronized demo dataset.

    Example: vagn ingest run1.bag run2.bag --out demo/ --image-topic /camera/image_raw/compressed
    """
    from vagn.ingest import ingest as run_ingest

    cfg = Config.from_yaml(config).with_overrides(
        topics={
            "scan": scan_topic,
            "image": image_topic,
            "cmd": cmd_topic,
            "odom": odom_topic,
            "plan": plan_topic,
            "planner_cmd": planner_cmd_topic,
        },
        ingest={"rate_hz": rate, "image_size": _parse_size(image_size)},
    )
    cfg.ingest.validate(cfg.source)
    with Progress(
        TextColumn("ingest"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("msgs"),
        TimeRemainingColumn(),
        console=err_console,
        transient=True,
        disable=not err_console.is_terminal,
    ) as bar:
        task = bar.add_task("ingest", total=None)
        result = run_ingest(
            bags,
            out,
            cfg,
            force=force,
            progress=lambda n: bar.advance(task, n),
            on_total=lambda total: bar.update(task, total=total),
        )
    for note in result.notes:
        err_console.print(f"[dim]{note}[/dim]", highlight=False)
    if result.drop_report:
        err_console.print(
            result.drop_report, style="yellow", highlight=False, markup=False, soft_wrap=True
        )
    dropped = result.dropped.get("total", 0)
    out_console.print(
        f"wrote {result.out}: {result.num_steps} steps ({dropped} dropped)", highlight=False
    )


@app.command()
def info(path: Annotated[Path, typer.Argument(help="a bag, or a demo directory")]) -> None:
    """Show what is in a bag (storage, duration, topics, types, counts) or a demo.

    Example: vagn info run1.bag
    """
    from vagn.ingest.info import describe

    out_console.print(describe(path), highlight=False, markup=False)


@app.command()
def world(
    demo: Annotated[Path, typer.Argument(help="demo directory (from vagn ingest)")],
    out: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--out", "-o", help="world directory to write (default: DEMO/world)"),
    ] = None,
    config: ConfigOpt = None,
    force: Annotated[bool, typer.Option("--force", help="replace an existing world")] = False,
) -> None:
    """Rebuild the world from the demo's own scans: DEMO/world/ (occupancy grid, the returns,
    the plan, world.png). Reads nothing but the demo directory.

    Example: vagn world runs/demo/demo
    """
    from vagn.sim.rebuilt import rebuild_world

    result = rebuild_world(demo, Config.from_yaml(config), out, force=force)
    c = result.manifest["counts"]
    out_console.print(
        f"wrote {result.path}: {c['occupied']} occupied, {c['free']} free, {c['unknown']} "
        f"unknown cells; {c['points']} returns kept from {c['scans']} scans; plan from "
        f"{result.plan_source} ({result.manifest['build_s']:.1f} s)", highlight=False)


@app.command("plan-case")
def plan_case(
    cases: Annotated[
        Path, typer.Argument(help="JSON Lines, one planning case a line (docs/plan_case.md)")
    ],
    no_trajectories: Annotated[
        bool, typer.Option("--no-trajectories", help="leave the per-sample list out")
    ] = False,
) -> None:
    """Print, per case, the command the ROS planner would choose and every sample's critic costs.

    Example: vagn plan-case cases.jsonl --no-trajectories
    """
    from vagn.planners.plan_cases import plan_cases

    for line in plan_cases(cases, with_trajectories=not no_trajectories):
        print(line)


@app.command("costmap-case")
def costmap_case(
    sequences: Annotated[
        Path, typer.Argument(help="JSON Lines, one sequence of laser updates a line "
                                  "(tests/data/costmap_golden/README.md)")
    ],
) -> None:
    """Print, per sequence, the local costmap after every update as costmap_2d builds it.

    Each line's `config` and `updates` (a golden line is accepted as it is) give one JSON line
    {"id", "states"}: per update the window's origin and size, the bounds, the lethal and
    inscribed cells, the cost histogram and SHA-1s, as ROS's golden file encodes them.

    Example: vagn costmap-case tests/data/costmap_golden/local_costmap.jsonl
    """
    from vagn.planners.costmap_case import costmap_cases

    for line in costmap_cases(sequences):
        print(line)


@app.command()
def simulate(
    out: Annotated[Path, typer.Option("--out", "-o", help="the bag to write")],
    course: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--course", help="course YAML (default: configs/courses/jackal_course.yaml)"),
    ] = None,
    fmt: Annotated[
        str, typer.Option("--format", help="ros1 | ros2-sqlite3 | ros2-mcap | mcap")
    ] = "ros1",
    seed: Annotated[int, typer.Option("--seed", help="sensor noise, lighting, the human")] = 0,
    config: ConfigOpt = None,
    segments: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--segments", help="ground truth to write (default: segments.yaml beside)"),
    ] = None,
    plot: Annotated[
        bool, typer.Option("--plot", help="also draw the run from above (PNG beside the bag)")
    ] = False,
    compressed: Annotated[
        bool, typer.Option("--compressed", help="JPEG images on /camera/image_raw/compressed")
    ] = False,
    image_size: Annotated[
        str | None, typer.Option("--image-size", help="camera resolution HxW, e.g. 256x320")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="replace existing outputs")] = False,
) -> None:
    """Drive the built-in course with the human-like demonstrator and write a real bag, plus the
    ground-truth segments.yaml (and with --plot a picture of the run).

    Example: vagn simulate --out runs/demo/demo.bag --seed 1 --plot
    """
    from vagn.sim.simulate import simulate as run_simulate

    camera = {"compressed": True if compressed else None, "image_size": _parse_size(image_size)}
    cfg = Config.from_yaml(config).with_overrides(sim={"camera": camera})
    cfg.sim.validate(cfg.source)
    plot_path = out.parent / f"{out.name.removesuffix(out.suffix) or out.name}.png" if plot else None
    with Progress(
        TextColumn("simulate"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("steps"),
        console=err_console,
        transient=True,
        disable=not err_console.is_terminal,
    ) as bar:
        task = bar.add_task("simulate", total=None)
        result = run_simulate(
            out,
            course=course,
            config=cfg,
            storage=fmt,
            seed=seed,
            segments=segments,
            plot=plot_path,
            force=force,
            progress=lambda done, total: bar.update(task, completed=done, total=total),
        )
    out_console.print(result.summary(), highlight=False)


@app.command()
def segment(
    demo: Annotated[Path, typer.Argument(help="demo directory (from vagn ingest)")],
    manual: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--manual", help="segments YAML by hand (contexts + time or step ranges)"),
    ] = None,
    auto: Annotated[bool, typer.Option("--auto", help="find the contexts automatically")] = False,
    contexts: Annotated[
        Optional[int],  # noqa: UP045
        typer.Option("--contexts", "-k", help="with --auto: how many (default: chosen)"),
    ] = None,
    truth: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--truth", help="with --auto: score against these segments (e.g. simulate's)"),
    ] = None,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    config: ConfigOpt = None,
) -> None:
    """Write DEMO/segments.yaml (and segments.png): the context of every step.

    With --auto the config's segment: section says how the camera sees the ground and the bins.

    Example: vagn segment runs/demo/demo --manual runs/demo/segments.yaml
    """
    from vagn.segment.core import segment as run_segment

    if contexts is not None and not auto:
        raise VagnError("--contexts goes with --auto")
    settings = Config.from_yaml(config).segment
    result = run_segment(demo, manual=manual, auto=auto, num_contexts=contexts, truth=truth,
                         seed=seed, settings=settings)
    out_console.print(result.summary(), highlight=False)


@app.command()
def tune(
    demo: Annotated[Path, typer.Argument(help="demo directory with segments.yaml")],
    out: Annotated[Path, typer.Option("--out", "-o", help="the library YAML to write")],
    config: ConfigOpt = None,
    segments: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--segments", help="segments YAML (default: DEMO/segments.yaml)"),
    ] = None,
    workers: Annotated[int, typer.Option("--workers", "-j", help="contexts in parallel")] = 1,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    budget: Annotated[
        Optional[int],  # noqa: UP045
        typer.Option("--budget", help="objective evaluations per context (default: config)"),
    ] = None,
    resume: Annotated[bool, typer.Option("--resume", help="continue a killed run")] = False,
    planner: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option("--planner", help="trajectory_planner (default) or dwa_local_planner"),
    ] = None,
    closed_loop: Annotated[
        Optional[bool],  # noqa: UP045
        typer.Option("--closed-loop/--no-closed-loop",
                     help="refine each set in the world rebuilt from the demo (default: "
                          "tune.closed_loop.enabled)"),
    ] = None,
    eq1_out: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--eq1-out", help="with --closed-loop: also write the Eq. 1 library here"),
    ] = None,
) -> None:
    """Tune the planner's parameters per context with CMA-ES (Eq. 1) into a library, then
    (--closed-loop) refine each context's set by driving move_base in the demo's rebuilt world.

    Example: vagn tune runs/demo/demo --out runs/demo/library.yaml --workers 2 --seed 0
    """
    from vagn.tune.core import tune as run_tune

    cfg = Config.from_yaml(config).with_overrides(planner={"name": planner})
    cfg.planner.validate(cfg.source, cfg.robot)
    cfg.tune.validate(cfg.source, cfg.planner.name)
    n_budget = budget if budget is not None else cfg.tune.budget
    with Progress(
        TextColumn("{task.description:>6}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("best loss {task.fields[best]}"),
        TimeRemainingColumn(),
        console=err_console,
        disable=not err_console.is_terminal,
    ) as bar:
        tasks: dict[str, Any] = {}

        def report(name: str, evaluations: int, total: int, best: float) -> None:
            if name not in tasks:
                tasks[name] = bar.add_task(name, total=total, best="-")
            bar.update(tasks[name], completed=min(evaluations, total), best=f"{best:.4f}")

        result = run_tune(demo, out, cfg, segments=segments, workers=workers, seed=seed,
                          budget=n_budget, resume=resume, progress=report,
                          closed_loop=closed_loop, eq1_out=eq1_out)
    table = Table(title=f"{result.library.planner} library → {result.path}")
    for col in ("context", "steps", "loss (defaults)", "loss (tuned)", "evaluations", "time (s)"):
        table.add_column(col, justify="right")
    for name, steps, before, after, evals, secs, fallback in result.table():
        table.add_row(name, str(steps), f"{before:.4f}",
                      "defaults (too few steps)" if fallback else f"{after:.4f}",
                      str(evals), f"{secs:.1f}")
    out_console.print(table)
    rows = result.closed_loop_table()
    if rows:
        cl = Table(title="closed loop (Eq. 1 set → refined set; held-out starts select)")
        for col in ("context", "starts", "held out", "train loss", "held-out loss", "chosen"):
            cl.add_column(col, justify="right")
        for name, starts, held, train, holdout, chosen in rows:
            cl.add_row(name, str(starts), str(held), train, holdout, chosen)
        out_console.print(cl)
        for line in result.whole_demo_lines():
            out_console.print(line, highlight=False)


@app.command("replay")
def replay_cmd(
    demo: Annotated[Path, typer.Argument(help="demo directory")],
    library: Annotated[Path, typer.Option("--library", "-l", help="library YAML (vagn tune)")],
    context: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option("--context", help="replay every step with this context's set"),
    ] = None,
    default: Annotated[
        bool, typer.Option("--default", help="replay every step with the default set")
    ] = False,
    out: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--out", "-o", help="where replay.csv and replay.png go (default: DEMO)"),
    ] = None,
    config: ConfigOpt = None,
) -> None:
    """Per step: the demonstrated command, the replayed one and move_base's own (planner_cmd),
    as CSV, with agreement figures and a plot.

    Example: vagn replay runs/demo/demo --library runs/demo/library.yaml --default
    """
    from vagn.tune.replay_report import replay_library

    summary = replay_library(demo, library, Config.from_yaml(config), context=context,
                             default=default, out_dir=out)
    out_console.print(summary.text(), highlight=False)


@app.command()
def train(
    demo: Annotated[Path, typer.Argument(help="demo directory with segments.yaml")],
    out: Annotated[Path, typer.Option("--out", "-o", help="the TorchScript model (.pt) to write; "
                                      "model.onnx and a report land beside it")],
    modality: Annotated[str, typer.Option("--modality", "-m", help="v (image) or vg "
                                          "(image + scan)")] = "vg",
    epochs: Annotated[
        Optional[int],  # noqa: UP045
        typer.Option("--epochs", help="at most this many epochs (default: config)"),
    ] = None,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    val_fraction: Annotated[
        Optional[float],  # noqa: UP045
        typer.Option("--val-fraction", help="validation share of every segment"),
    ] = None,
    segments: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--segments", help="segments YAML (default: DEMO/segments.yaml)"),
    ] = None,
    config: ConfigOpt = None,
) -> None:
    """Train the context predictor (Eq. 2) on the demo's segments and export it as TorchScript
    and ONNX, with the confusion matrix printed and saved as PNG.

    Example: vagn train runs/demo/demo --modality vg --out runs/demo/model_vg.pt --seed 0
    """
    from vagn.context.core import format_confusion
    from vagn.context.core import train as run_train

    cfg = Config.from_yaml(config)
    with Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("val loss {task.fields[loss]} accuracy {task.fields[acc]}"),
        console=err_console, disable=not err_console.is_terminal,
    ) as bar:
        task = bar.add_task("epoch", total=epochs or cfg.context.epochs, loss="-", acc="-")

        def report(epoch: int, total: int, _train: float, val: float, acc: float) -> None:
            bar.update(task, completed=epoch, loss=f"{val:.3f}", acc=f"{acc:.1%}")

        def report_refit(epoch: int, total: int) -> None:
            bar.update(task, description="refit on every frame", completed=epoch, total=total,
                       loss="-", acc="-")

        result = run_train(demo, out, cfg, modality.lower(), epochs=epochs, seed=seed,
                           val_fraction=val_fraction, segments=segments, on_epoch=report,
                           on_refit_epoch=report_refit)
    refit = (f"; exported: refit on all {result.refit_steps} frames for {result.best_epoch} "
             "epochs" if result.refit_steps else "")
    out_console.print(f"{modality.upper()} on {result.device}: validation accuracy "
                      f"{result.val_accuracy:.1%} (best epoch {result.best_epoch} of "
                      f"{result.epochs_run}){refit}", highlight=False)
    out_console.print(format_confusion(result.confusion, result.contexts), highlight=False)
    out_console.print(f"wrote {result.model_path}, {result.onnx_path}, {result.report_path}, "
                      f"{result.confusion_png}", highlight=False)


@app.command()
def predict(
    model: Annotated[Path, typer.Argument(help="model.pt or model.onnx (vagn train)")],
    source: Annotated[Path, typer.Argument(help="a demo directory or a bag")],
    out: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--out", "-o", help="CSV to write (default: DEMO/predictions.csv or "
                     "BAG.predictions.csv)"),
    ] = None,
    config: ConfigOpt = None,
) -> None:
    """Per-step predicted contexts and confidence (and the runtime policy's active set), with
    agreement with the segment labels when the demo has them.

    Example: vagn predict runs/demo/model_vg.pt runs/demo/demo
    """
    from vagn.context.core import predict as run_predict

    result = run_predict(model, source, Config.from_yaml(config), out)
    counts = {c: int((result.predicted == k).sum()) for k, c in enumerate(result.contexts)}
    out_console.print(f"{len(result.predicted)} steps → {result.csv_path}; predicted: "
                      + ", ".join(f"{c} {n}" for c, n in counts.items()), highlight=False)
    if result.agreement is not None:
        for what, agreement, recall in (
                ("agreement with segments.yaml", result.agreement, result.recall),
                ("the runtime policy's active set", result.active_agreement, result.active_recall)):
            out_console.print(f"{what}: {agreement:.1%}; recall: "
                              + ", ".join(f"{c} {r:.1%}" for c, r in recall.items()),
                              highlight=False)


@app.command("export")
def export_cmd(
    library: Annotated[Path, typer.Option("--library", "-l", help="library YAML (vagn tune)")],
    model: Annotated[Path, typer.Option("--model", "-m", help="model.pt (vagn train; its "
                                        "model.onnx beside it)")],
    out: Annotated[Path, typer.Option("--out", "-o", help="the bundle directory to write")],
    config: ConfigOpt = None,
    inflation_layer: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option("--inflation-layer", help="the local costmap's inflation plugin name on "
                     "the robot (default: config local_costmap.inflation_layer)"),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="replace an existing bundle")] = False,
) -> None:
    """Write the robot bundle: model, library, ROS1 (and for dwa_local_planner, Nav2) parameter
    files per context, the node's settings, a README and a manifest of sha256 hashes.

    Example: vagn export --library runs/demo/library.yaml --model runs/demo/model_vg.pt --out bundle/
    """
    from vagn.runtime.bundle import export_bundle

    cfg = Config.from_yaml(config).with_overrides(
        local_costmap={"inflation_layer": inflation_layer})
    result = export_bundle(library, model, out, cfg, force=force)
    out_console.print(result.summary(), highlight=False, markup=False)


@app.command("bundle-check")
def bundle_check(
    bundle: Annotated[Path, typer.Argument(help="a bundle directory (vagn export)")],
) -> None:
    """Verify a bundle: every file's sha256, the formats of its files, and that the model's
    contexts are the library's.

    Example: vagn bundle-check bundle/
    """
    from vagn.runtime.bundle import check_bundle

    out_console.print(check_bundle(bundle).summary(), highlight=False, markup=False)


@app.command()
def evaluate(
    demo: Annotated[Path, typer.Argument(help="the demo the library was tuned on")],
    out: Annotated[Path, typer.Option("--out", "-o", help="the report directory to write")],
    bundle_vg: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--bundle-vg", help="bundle of the VG predictor (VAGN-VG, VAGN-oracle)"),
    ] = None,
    bundle_v: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--bundle-v", help="bundle of the V predictor (VAGN-V)"),
    ] = None,
    bundle_vg_eq1: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--bundle-vg-eq1", help="the VG bundle of the Eq. 1 library "
                     "(VAGN-VG-eq1, VAGN-oracle-eq1)"),
    ] = None,
    bundle_v_eq1: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--bundle-v-eq1", help="the V bundle of the Eq. 1 library (VAGN-V-eq1)"),
    ] = None,
    bundle_vg_single: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--bundle-vg-single", help="a bundle of the single-frame VG predictor "
                     "(context.memory_m 0: VAGN-VG-single)"),
    ] = None,
    bundle_v_single: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--bundle-v-single", help="a bundle of the single-frame V predictor "
                     "(VAGN-V-single)"),
    ] = None,
    single_theta: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--single-theta", help="library with one set over the whole demo"),
    ] = None,
    course: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--course", help="course YAML to drive (default: the built-in course "
                     "the simulator recorded the demo on; required for a real robot's demo)"),
    ] = None,
    demonstrator_seed: Annotated[
        Optional[int],  # noqa: UP045
        typer.Option("--demonstrator-seed", help="compare against the simulator's "
                     "demonstrator on --course, run with this seed (required on another "
                     "course than the demo's, and for a real robot's demo)"),
    ] = None,
    trials: Annotated[int, typer.Option("--trials", help="trials per method")] = 10,
    methods: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option("--methods", help="comma-separated subset (default: all eight, and the "
                     "-eq1 and -single rows of the bundles given)"),
    ] = None,
    workers: Annotated[int, typer.Option("--workers", "-j")] = 1,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    config: ConfigOpt = None,
) -> None:
    """Closed-loop evaluation of every method in the simulator: metrics, Tables I–III, plots.

    Example: vagn evaluate runs/demo/demo --bundle-vg runs/demo/bundle --bundle-v
    runs/demo/bundle-v --single-theta runs/demo/library_single.yaml --out runs/demo/report

    On another course: add --course configs/courses/l_course.yaml --demonstrator-seed 0.
    """
    from vagn.eval.core import evaluate as run_evaluate

    chosen = tuple(x.strip() for x in methods.split(",")) if methods else None
    with Progress(TextColumn("{task.description:>12}"), BarColumn(), MofNCompleteColumn(),
                  console=err_console, disable=not err_console.is_terminal) as bar:
        tasks: dict[str, Any] = {}

        def report(method: str, done: int, total: int) -> None:
            if method not in tasks:
                tasks[method] = bar.add_task(method, total=total)
            bar.update(tasks[method], completed=done)

        result = run_evaluate(demo, out, Config.from_yaml(config), bundle_v=bundle_v,
                              bundle_vg=bundle_vg, single_theta=single_theta, course=course,
                              trials=trials, seed=seed, workers=workers, methods=chosen,
                              progress=report, demonstrator_seed=demonstrator_seed,
                              bundle_v_eq1=bundle_v_eq1, bundle_vg_eq1=bundle_vg_eq1,
                              bundle_v_single=bundle_v_single,
                              bundle_vg_single=bundle_vg_single)
    out_console.print((out / "tables.md").read_text(), highlight=False, markup=False)
    out_console.print(f"report: {result.out} ({result.wall_s:.0f} s)", highlight=False)


@app.command()
def pipeline(
    pipeline_file: Annotated[Path, typer.Argument(help="pipeline YAML, e.g. configs/pipeline.yaml")],
) -> None:
    """Run simulate → ingest → segment → tune → train → export → evaluate into one directory,
    skipping stages whose inputs have not changed.

    Example: vagn pipeline configs/pipeline.yaml
    """
    from vagn.pipeline import run_pipeline

    result = run_pipeline(pipeline_file, log=lambda line: err_console.print(line,
                                                                               highlight=False))
    out_console.print(f"report: {result.report}/tables.md (and metrics.json, plots); bundle: "
                      f"{result.bundle}", highlight=False)


def main() -> None:
    """Entry point: click handles usage errors (exit 2) and --help; vagn's own bad-input errors
    print one line and exit 2."""
    try:
        app()
    except VagnError as err:
        err_console.print(f"error: {err.message}", highlight=False, markup=False, soft_wrap=True)
        sys.exit(err.exit_code)


if __name__ == "__main__":
    main()
