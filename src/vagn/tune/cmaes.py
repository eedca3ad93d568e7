"""CMA-ES for one context, with pycma's ask/tell loop and a checkpoint after every generation.

The search runs in ROS units inside the parameter boxes (`bounds`), with `CMA_stds` set to each
box's width, so `sigma0` is a fraction of the box for every parameter alike — the boxes
normalise the search — while integer parameters (vx_samples, vtheta_samples) stay on their own
integer grid, declared to cma as `integer_variables`. It starts from the configured defaults,
whose loss is evaluated first (so the result is never worse than the defaults). A whole
population is evaluated in one batched replay. The loss is piecewise constant (the planner
chooses one of its sampled commands), so cma's own stopping rules (flat fitness, tolerances)
can fire long before the budget is spent: the run then restarts around the best point with a
doubled population (IPOP) until the budget is used.

Resuming: the optimizer is pickled after every `tell`, together with numpy's global random
state — with integer variables cma draws from it, so the pickle alone would not continue
identically — and the best point so far; on loading, cma's sampler is bound to the global
state again (the pickle made it a private copy). A resumed run asks the same populations an
unbroken run would have asked and ends with the identical result.
"""

from __future__ import annotations

import pickle
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vagn.atomic import write_with
from vagn.errors import VagnError
from vagn.tune.objective import ContextObjective

Progress = Callable[[int, float], None]  # (evaluations so far, best loss so far)


@dataclass(frozen=True)
class ContextFit:
    values: dict[str, float | int]
    loss_default: float
    loss_tuned: float
    evaluations: int
    generations: int
    restarts: int
    seed: int
    time_s: float


def context_seed(seed: int, index: int) -> int:
    """The context's own seed: independent of which worker runs it, or in which order."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0] % (2**31 - 1)) + 1


def run_cmaes(
    objective: ContextObjective,
    *,
    budget: int,
    popsize: int,
    sigma0: float,
    seed: int,
    checkpoint: Path | None = None,
    resume: bool = False,
    fingerprint: str = "",
    progress: Progress | None = None,
) -> ContextFit:
    import cma

    state = _load(checkpoint, fingerprint) if (resume and checkpoint is not None) else None
    if state is not None and state.get("done"):
        fit: ContextFit = state["fit"]
        if progress is not None:
            progress(fit.evaluations, fit.loss_tuned)
        return fit
    started = time.perf_counter()
    lower, upper = objective.lower, objective.upper
    width = np.maximum(upper - lower, 1e-12)

    def start(x0: np.ndarray, restart: int) -> Any:
        """A fresh optimizer; restarts (IPOP) double the population and take their own seed."""
        opts: dict[str, Any] = {
            "bounds": [lower.tolist(), upper.tolist()],
            "CMA_stds": width.tolist(),
            "popsize": popsize * 2 ** min(restart, 3),
            "seed": seed + 7919 * restart,
            "maxfevals": budget,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
        }
        if objective.integer_indices:
            opts["integer_variables"] = objective.integer_indices
        np.random.seed(opts["seed"])  # cma's integer handling draws from the global state
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return cma.CMAEvolutionStrategy(x0.tolist(), sigma0, opts)

    if state is None:
        x0 = objective.start
        es = start(x0, 0)
        loss0 = float(objective.losses(x0[None, :])[0])
        best_x, best_loss, evaluations, generations, elapsed = x0.copy(), loss0, 1, 0, 0.0
        restarts = 0
    else:
        es = state["es"]
        # the pickle turned cma's sampler (bound to numpy's global RandomState) into a copy;
        # rebind it, so that sampling and the integer handling share one stream again
        es.opts["randn"] = np.random.randn
        if hasattr(es.sm, "randn"):
            es.sm.randn = np.random.randn
        np.random.set_state(state["np_random"])
        loss0, best_x, best_loss = state["loss0"], state["best_x"], state["best_loss"]
        evaluations, generations, elapsed = (
            state["evaluations"], state["generations"], state["elapsed"]
        )
        restarts = state["restarts"]
    if progress is not None:
        progress(evaluations, best_loss)
    while evaluations < budget:
        if es.stop():
            # the loss is piecewise constant (the planner picks one of its samples), so cma's
            # flat-fitness and tolerance stops come early: restart around the best point
            restarts += 1
            es = start(best_x, restarts)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            population = np.asarray(es.ask())
        losses = objective.losses(population)
        if not np.all(np.isfinite(losses)):  # the objective guards this; never feed NaN
            raise VagnError("internal error: a non-finite loss reached CMA-ES")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            es.tell(list(population), losses.tolist())
        evaluations += len(population)
        generations += 1
        k = int(np.argmin(losses))
        if losses[k] < best_loss:
            best_loss, best_x = float(losses[k]), population[k].copy()
        if checkpoint is not None:
            _save(checkpoint, {
                "fingerprint": fingerprint, "done": False, "es": es,
                "np_random": np.random.get_state(), "loss0": loss0, "best_x": best_x,
                "best_loss": best_loss, "evaluations": evaluations, "generations": generations,
                "restarts": restarts, "elapsed": elapsed + time.perf_counter() - started,
            })
        if progress is not None:
            progress(evaluations, best_loss)
    fit = ContextFit(
        values=objective.values(best_x), loss_default=loss0, loss_tuned=best_loss,
        evaluations=evaluations, generations=generations, restarts=restarts, seed=seed,
        time_s=elapsed + time.perf_counter() - started,
    )
    if checkpoint is not None:
        _save(checkpoint, {"fingerprint": fingerprint, "done": True, "fit": fit})
    return fit


def _save(path: Path, state: dict[str, Any]) -> None:
    data = pickle.dumps(state)
    write_with(path, lambda tmp: tmp.write_bytes(data))


def _load(path: Path, fingerprint: str) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        state: dict[str, Any] = pickle.loads(path.read_bytes())
    except Exception:  # a checkpoint from another vagn or a damaged file: start this one afresh
        return None
    if state.get("fingerprint") != fingerprint:
        raise VagnError(
            f"{path}: this checkpoint belongs to another run (demo, segments, config, seed or "
            "budget differ); run without --resume to start afresh"
        )
    return state
