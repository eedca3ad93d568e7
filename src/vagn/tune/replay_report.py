"""`vagn replay`: what the planner model commands on every step of a demo with a library's
parameters, beside what the human commanded and, when the bag logged it, what move_base itself
commanded (`planner_cmd`).

With `--default` and the robot's own parameters, agreement with `planner_cmd` is how a user
checks on their own bag that vagn's planner model matches the planner their robot ran. Without
`--context`/`--default` each step is replayed with its own context's set (from the demo's
segments). Writes `replay.csv` (one row per step) and `replay.png` (speed and turn-rate
profiles), and returns summary figures.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vagn.atomic import write_text, write_with
from vagn.config import Config
from vagn.errors import VagnError
from vagn.ingest import Demo
from vagn.planners.replay import build_steps, replay
from vagn.segment.segments import Segmentation
from vagn.tune.library import Library


@dataclass(frozen=True)
class ReplaySummary:
    csv: Path
    plot: Path
    which: str
    steps: int
    mae_v_demo: float
    mae_w_demo: float
    mae_v_planner: float | None  #: against planner_cmd, where the bag has it
    mae_w_planner: float | None
    planner_steps: int
    loss: float  #: Eq. 1 against the demonstration (mean over steps)

    def text(self) -> str:
        lines = [
            f"replayed {self.steps} steps with {self.which}: wrote {self.csv} and {self.plot}",
            f"  vs the demonstration: mean |Δv| {self.mae_v_demo:.3f} m/s, mean |Δω| "
            f"{self.mae_w_demo:.3f} rad/s, loss {self.loss:.4f}",
        ]
        if self.mae_v_planner is not None:
            lines.append(
                f"  vs move_base's own command ({self.planner_steps} steps): mean |Δv| "
                f"{self.mae_v_planner:.3f} m/s, mean |Δω| {self.mae_w_planner:.3f} rad/s"
            )
        else:
            lines.append("  (the bag has no planner_cmd topic to compare with)")
        return "\n".join(lines)


def replay_library(
    demo_dir: Path,
    library_path: Path,
    config: Config,
    *,
    context: str | None = None,
    default: bool = False,
    out_dir: Path | None = None,
) -> ReplaySummary:
    if context is not None and default:
        raise VagnError("give --context NAME or --default, not both")
    library = Library.load(library_path)
    demo = Demo.load(demo_dir)
    n = demo.num_steps
    if default or context is not None:
        values = library.values(None if default else context)
        sets = {0: values}
        which_step = np.zeros(n, dtype=np.int64)
        which = "the default set" if default else f"context {context}'s set"
        names = ["default" if default else str(context)] * n
    else:
        seg_path = Path(demo_dir) / "segments.yaml"
        if not seg_path.is_file():
            raise VagnError(f"{seg_path}: no segments; give --context NAME or --default")
        seg = Segmentation.load(seg_path)
        which_step = seg.labels(np.asarray(demo.stamp_ns), where=str(seg_path))
        sets = {k: library.values(c) for k, c in enumerate(seg.contexts)}
        which = "each step's own context set"
        names = [seg.contexts[k] for k in which_step]
    space = library.space
    fixed = library.fixed or dict(config.planner.fixed(config.robot))
    csf = float(library.meta.get("cost_scaling_factor", config.local_costmap.cost_scaling_factor))
    steps = build_steps(demo, config)
    cmds = np.zeros((n, 3))
    for k, values in sets.items():
        chosen = np.flatnonzero(which_step == k)
        if len(chosen) == 0:
            continue
        params = {**fixed, **space.planner_params(values)}
        radius = float(space.inflation_params(values).get("inflation_radius", 0.0))
        cmds[chosen] = replay([steps[i] for i in chosen], space.planner, params, radius, csf)
    human = np.asarray(demo.command, dtype=np.float64)
    planner = demo.planner_command
    planner = np.full((n, 2), np.nan) if planner is None else np.asarray(planner, np.float64)
    out_dir = Path(out_dir) if out_dir is not None else Path(demo_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t = np.asarray(demo.stamp_ns, dtype=np.float64) / 1e9
    t = t - t[0]
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["step", "time_s", "set", "demo_v", "demo_w", "replay_v", "replay_w",
                     "planner_v", "planner_w"])
    for i in range(n):
        writer.writerow([i, f"{t[i]:.3f}", names[i], f"{human[i, 0]:.4f}", f"{human[i, 1]:.4f}",
                         f"{cmds[i, 0]:.4f}", f"{cmds[i, 2]:.4f}",
                         "" if np.isnan(planner[i, 0]) else f"{planner[i, 0]:.4f}",
                         "" if np.isnan(planner[i, 1]) else f"{planner[i, 1]:.4f}"])
    csv_path = out_dir / "replay.csv"
    write_text(csv_path, buf.getvalue())
    plot_path = _plot(out_dir / "replay.png", t, human, cmds, planner, which)
    wv = library.meta.get("weights", {}).get("v", config.tune.weight_v)
    ww = library.meta.get("weights", {}).get("w", config.tune.weight_w)
    dv, dw = cmds[:, 0] - human[:, 0], cmds[:, 2] - human[:, 1]
    has = np.isfinite(planner[:, 0])
    return ReplaySummary(
        csv=csv_path, plot=plot_path, which=which, steps=n,
        mae_v_demo=float(np.abs(dv).mean()), mae_w_demo=float(np.abs(dw).mean()),
        mae_v_planner=float(np.abs(cmds[has, 0] - planner[has, 0]).mean()) if has.any() else None,
        mae_w_planner=float(np.abs(cmds[has, 2] - planner[has, 1]).mean()) if has.any() else None,
        planner_steps=int(has.sum()), loss=float(np.sqrt(wv * dv**2 + ww * dw**2).mean()),
    )


def _plot(out: Path, t: np.ndarray, human: np.ndarray, cmds: np.ndarray, planner: np.ndarray,
          which: str) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 6), layout="constrained")
    FigureCanvasAgg(fig)
    ax_v, ax_w = fig.subplots(2, 1, sharex=True)
    for ax, col_h, col_r, label in ((ax_v, 0, 0, "v (m/s)"), (ax_w, 1, 2, "ω (rad/s)")):
        ax.plot(t, human[:, col_h], color="k", lw=1.2, label="demonstration")
        ax.plot(t, cmds[:, col_r], color="tab:orange", lw=1.0, label=f"replay ({which})")
        if np.isfinite(planner[:, col_h]).any():
            ax.plot(t, planner[:, col_h], color="tab:blue", lw=0.8, alpha=0.8,
                    label="move_base (planner_cmd)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    ax_v.legend(fontsize=8, loc="upper right")
    ax_w.set_xlabel("time (s)")
    return write_with(out, lambda tmp: fig.savefig(tmp, format="png", dpi=90))
