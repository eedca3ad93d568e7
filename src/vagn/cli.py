"""The `vagn` command line: one thin command per stage, each calling one public function.

User errors (`VagnError`) print one line and exit with code 2; no traceback.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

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


@app.command("plan-case")
def plan_case(
    cases: Annotated[
        Path, typer.Argument(help="JSON Lines, one planning case a line (specs/plan_case.md)")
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
