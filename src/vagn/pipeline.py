"""`vagn pipeline CONFIG`: every stage from one YAML into one output directory.

simulate → ingest → segment (by hand, from the simulator's ground truth, as the paper) → tune
(the library, and single-θ: one set over the whole demonstration) → train (V and VG) → export
(a bundle per predictor) → evaluate: on the course the demo was simulated on, against the demo
itself (`vagn evaluate` checks that the demo's manifest records that course), and on the
generalisation course, against the simulator's demonstrator there with `seed`; both courses
are passed explicitly.

A stage is skipped when its inputs have not changed: each records, in `OUT/.pipeline/`, a
key over its settings, the contents of its input files and vagn's own source (results depend
on the code as much as on the inputs: after an upgrade or an edit every stage runs again); a
stage runs again when the key differs or an output is missing (and then every stage after it
sees new inputs). At the end it logs each stage's wall time (a skipped stage's from the run
that made its outputs, recorded in its stamp).

The pipeline file (every key optional; unknown keys are errors)::

    out: runs/demo
    config: configs/jackal.yaml        # the vagn config (null: the defaults)
    course: configs/courses/jackal_course.yaml
    seed: 0
    workers: 2
    budget: null                       # tuning: evaluations per context (null: the config's)
    epochs: null                       # training (null: the config's)
    trials: 10
    generalisation: {course: configs/courses/l_course.yaml, trials: 10}   # or null
    closed_loop: true                  # tune: refine the sets in closed loop (false: Eq. 1)
    full: false                        # VAGN-V-eq1 too, and the single-frame predictors

With `closed_loop`, tune writes the refined `library.yaml` and the Eq. 1 `library_eq1.yaml`;
export makes the Eq. 1 VG bundle (`bundle-eq1`) beside the refined ones; the evaluation adds
the rows VAGN-VG-eq1 and VAGN-oracle-eq1 (and, `full`, VAGN-V-eq1 from `bundle-v-eq1`).
The predictors are the memory networks (`context.memory_m`); `full` also trains the paper's
single-frame ones (`model_{v,vg}_single.pt`, bundles `bundle-{v,vg}-single` with the refined
library) and evaluates them beside them (VAGN-V-single, VAGN-VG-single).
single-θ stays the Eq. 1 set over the whole demonstration, as the paper's baseline.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vagn.atomic import write_text
from vagn.config import Config, read_yaml
from vagn.errors import VagnError
from vagn.sim.course import COURSES_DIR

ROOT = Path(__file__).resolve().parents[2]
Log = Callable[[str], None]


@dataclass(frozen=True)
class Generalisation:
    course: str = str(COURSES_DIR / "l_course.yaml")
    trials: int = 10


@dataclass(frozen=True)
class PipelineConfig:
    out: str = "runs/demo"
    config: str | None = None
    course: str = str(COURSES_DIR / "jackal_course.yaml")
    seed: int = 0
    workers: int = 2
    budget: int | None = None
    epochs: int | None = None
    trials: int = 10
    generalisation: Generalisation | None = field(default_factory=Generalisation)
    closed_loop: bool = True
    full: bool = False
    base: Path = Path(".")  #: relative paths are relative to the pipeline file's directory

    @classmethod
    def from_yaml(cls, path: Path) -> PipelineConfig:
        data = read_yaml(Path(path), "pipeline file") or {}
        if not isinstance(data, dict):
            raise VagnError(f"{path}: the top level must be a mapping")
        known = {f.name for f in dataclasses.fields(cls)} - {"base"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise VagnError(f"{path}: unknown key '{unknown[0]}' (known: {', '.join(sorted(known))})")
        gen = data.pop("generalisation", {})
        if gen is not None:
            if not isinstance(gen, dict) or set(gen) - {"course", "trials"}:
                raise VagnError(f"{path}: generalisation takes course and trials (or null)")
            gen = Generalisation(**gen)
        try:
            cfg = cls(**data, generalisation=gen, base=Path(path).resolve().parent)
        except TypeError as err:
            raise VagnError(f"{path}: {err}") from None
        for name in ("closed_loop", "full"):
            if not isinstance(getattr(cfg, name), bool):
                raise VagnError(f"{path}: {name} must be true or false")
        for name in ("seed", "workers", "trials"):
            if not isinstance(getattr(cfg, name), int) or getattr(cfg, name) < (name != "seed"):
                raise VagnError(f"{path}: {name} must be a whole number ≥ 1 (seed ≥ 0)")
        return cfg

    def path(self, value: str) -> Path:
        p = Path(value)
        return p if p.is_absolute() else (self.base / p).resolve()


def _digest(*parts: Any) -> str:
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, Path):
            if part.is_dir():
                for f in sorted(part.rglob("*")):
                    if f.is_file() and f.suffix in (".json", ".yaml", ".npy"):
                        h.update(f.relative_to(part).as_posix().encode())
                        h.update(f.read_bytes())
            elif part.is_file():
                h.update(part.read_bytes())
            else:
                h.update(b"<missing>")
        else:
            h.update(json.dumps(part, sort_keys=True, default=str).encode())
    return h.hexdigest()


def _code_digest() -> str:
    """A digest of vagn's Python source, part of every stage's key."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


class _Stages:
    def __init__(self, out: Path, log: Log) -> None:
        self.code = _code_digest()
        self.dir = out / ".pipeline"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.log = log
        self.ran: list[str] = []
        self.skipped: list[str] = []
        #: per stage: the wall time (s) of its last run, this one's or (skipped) the stamped one
        self.wall_s: dict[str, float | None] = {}

    def run(self, name: str, key: str, outputs: list[Path], work: Callable[[], None]) -> None:
        key = _digest(key, self.code)
        stamp = self.dir / f"{name}.json"
        if stamp.is_file() and all(o.exists() for o in outputs):
            stamped = json.loads(stamp.read_text())
            if stamped.get("key") == key:
                self.log(f"{name}: up to date")
                self.skipped.append(name)
                self.wall_s[name] = stamped.get("wall_s")
                return
        self.log(f"{name} ...")
        stamp.unlink(missing_ok=True)
        t0 = time.perf_counter()
        work()
        wall_s = time.perf_counter() - t0
        write_text(stamp, json.dumps({"key": key, "wall_s": round(wall_s, 3)}) + "\n")
        self.ran.append(name)
        self.wall_s[name] = wall_s

    def timing_lines(self) -> list[str]:
        """The stages' wall times, one line each, and the total of the stages run now."""
        lines = []
        for name, wall_s in self.wall_s.items():
            when = "" if name in self.ran else " (skipped: up to date; its last run)"
            shown = "?" if wall_s is None else f"{wall_s:7.1f} s"
            lines.append(f"  {name:<9} {shown}{when}")
        total = sum(self.wall_s[n] or 0.0 for n in self.ran)
        lines.append(f"  {'total':<9} {total:7.1f} s (stages run now)")
        return lines


@dataclass(frozen=True)
class PipelineResult:
    out: Path
    report: Path
    bundle: Path
    ran: list[str]
    skipped: list[str]
    wall_s: dict[str, float | None]  #: per stage (s): this run's, or its last run's if skipped


def run_pipeline(pipeline_file: Path, log: Log = print) -> PipelineResult:
    p = PipelineConfig.from_yaml(pipeline_file)
    out = p.path(p.out)
    config_file = p.path(p.config) if p.config else None
    config = Config.from_yaml(config_file)
    course = p.path(p.course)
    stages = _Stages(out, log)
    cfg_key = config.to_dict()
    bag, truth, demo = out / "demo.bag", out / "segments.yaml", out / "demo"

    def simulate() -> None:
        from vagn.sim.simulate import simulate as run

        run(bag, course=course, config=config, seed=p.seed, segments=truth,
            plot=out / "demo.png", force=True)

    stages.run("simulate", _digest("simulate", cfg_key["sim"], cfg_key["robot"], p.seed, course),
               [bag, truth], simulate)

    def ingest() -> None:
        from vagn.ingest import ingest as run

        run([bag], demo, config, force=True)

    stages.run("ingest", _digest("ingest", cfg_key, bag), [demo / "manifest.json"], ingest)

    def segment() -> None:
        from vagn.segment.core import segment as run

        run(demo, manual=truth)

    stages.run("segment", _digest("segment", demo / "manifest.json", truth),
               [demo / "segments.yaml"], segment)

    library, single, single_segments = (out / "library.yaml", out / "library_single.yaml",
                                        out / "single_segments.yaml")
    library_eq1 = out / "library_eq1.yaml"
    libraries = [library, single] + ([library_eq1] if p.closed_loop else [])

    def tune() -> None:
        from vagn.tune.core import tune as run

        run(demo, library, config, workers=p.workers, seed=p.seed, budget=p.budget,
            closed_loop=p.closed_loop, eq1_out=library_eq1 if p.closed_loop else None)
        _single_context_segments(demo, single_segments)
        run(demo, single, config, segments=single_segments, workers=p.workers, seed=p.seed,
            budget=p.budget, closed_loop=False)

    stages.run("tune", _digest("tune", cfg_key, p.seed, p.budget, p.closed_loop,
                               demo / "manifest.json", demo / "segments.yaml"), libraries, tune)

    models = {m: out / f"model_{m}.pt" for m in ("v", "vg")}
    if p.full:  # the paper's single-frame predictors beside the memory ones
        models.update({f"{m}-single": out / f"model_{m}_single.pt" for m in ("v", "vg")})
    single_frame = config.with_overrides(context={"memory_m": 0.0})

    def train() -> None:
        from vagn.context.core import train as run

        for key, path in models.items():
            modality, _, kind = key.partition("-")
            run(demo, path, single_frame if kind == "single" else config, modality,
                epochs=p.epochs, seed=p.seed)

    stages.run("train", _digest("train", cfg_key, p.seed, p.epochs, demo / "manifest.json",
                                demo / "segments.yaml"), list(models.values()), train)

    bundles = {"vg": out / "bundle", "v": out / "bundle-v"}
    # (modality, library) of each bundle
    made = {"vg": ("vg", library), "v": ("v", library)}
    if p.closed_loop:
        bundles["vg-eq1"] = out / "bundle-eq1"
        made["vg-eq1"] = ("vg", library_eq1)
        if p.full:
            bundles["v-eq1"] = out / "bundle-v-eq1"
            made["v-eq1"] = ("v", library_eq1)
    if p.full:
        for modality in ("v", "vg"):
            bundles[f"{modality}-single"] = out / f"bundle-{modality}-single"
            made[f"{modality}-single"] = (f"{modality}-single", library)

    def export() -> None:
        from vagn.runtime.bundle import export_bundle

        for key, path in bundles.items():
            modality, lib = made[key]
            export_bundle(lib, models[modality], path, config, force=True)

    stages.run("export", _digest("export", cfg_key, *libraries, *models.values(),
                                 *(m.with_suffix(".onnx") for m in models.values()),
                                 sorted(bundles)),
               [b / "manifest.json" for b in bundles.values()], export)

    report = out / "report"
    # (course, report, trials, demonstrator seed): None compares against the demo itself, which
    # was simulated on `course`; elsewhere the demonstrator drives with the demo's own seed
    runs: list[tuple[Path, Path, int, int | None]] = [(course, report, p.trials, None)]
    if p.generalisation is not None:
        gen_course = p.path(p.generalisation.course)
        runs.append((gen_course, report / f"generalisation-{gen_course.stem}",
                     p.generalisation.trials, p.seed))

    def evaluate() -> None:
        from vagn.eval.core import evaluate as run

        for c, where, n, demonstrator_seed in runs:
            run(demo, where, config, bundle_v=bundles["v"], bundle_vg=bundles["vg"],
                single_theta=single, course=c, trials=n, seed=p.seed, workers=p.workers,
                baselines_dir=out / "baselines", e2e_epochs=p.epochs,
                demonstrator_seed=demonstrator_seed, bundle_vg_eq1=bundles.get("vg-eq1"),
                bundle_v_eq1=bundles.get("v-eq1"), bundle_vg_single=bundles.get("vg-single"),
                bundle_v_single=bundles.get("v-single"))

    stages.run("evaluate", _digest("evaluate", cfg_key, p.seed, p.trials, p.epochs,
                                   str(p.generalisation), course, demo / "manifest.json",
                                   single, *(b / "manifest.json" for b in bundles.values())),
               [report / "metrics.json"], evaluate)
    log("stage wall times:")
    for line in stages.timing_lines():
        log(line)
    return PipelineResult(out, report, bundles["vg"], stages.ran, stages.skipped,
                          dict(stages.wall_s))


def _single_context_segments(demo_dir: Path, out: Path) -> None:
    """One context over the whole demonstration: single-θ (APPLD's "all contexts")."""
    from vagn.ingest import Demo
    from vagn.segment.segments import from_labels

    demo = Demo.load(demo_dir)
    step_s = float(np.median(np.diff(demo.stamp_ns))) / 1e9 if demo.num_steps > 1 else 0.05
    seg = from_labels(("ALL",), demo.stamp_ns, np.zeros(demo.num_steps, dtype=np.int64),
                      step_s, "vagn pipeline: single-theta (one context)")
    seg.write(out)
