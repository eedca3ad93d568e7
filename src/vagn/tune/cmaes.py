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

The sample counts (vx_samples, vtheta_samples) need more than cma's integer handling: one more
or one fewer sample moves every sampled velocity, so in them the loss is a needle — the right
pair is far better than both its neighbours, and a parity (an odd vtheta_samples includes
ω = 0) runs through the rest. And some continuous parameters mean most at a bound
(inflation_radius 0: no berth at all), which CMA-ES approaches but never reaches. At fixed
points of the budget (`SWEEP_AT`) and whenever cma stops, vagn therefore sweeps each
parameter with the others held at the best point — the integers over their whole box, the
continuous ones over `SWEEP_GRID` points from bound to bound, one batched replay per
parameter, up to `SWEEP_ROUNDS` rounds — then restarts CMA-ES from the result with half the
step size. The sweeps count against the budget.

The sweeps move one parameter at a time, but the sample set is a needle in two parameters at
once — (max_vel_theta, vtheta_samples) and (max_vel_x, vx_samples) together place the sampled
commands — and the right weights only pay off once the demonstrated commands are among the
samples. After each sweep vagn therefore screens the sample sets by their lower bound on the
loss (`vagn.tune.sample_sets`: how close the nearest sample comes to each demonstrated
command, whatever the weights; no replay, so no evaluations; ties go to the fewer samples,
since a superset bounds as low). The best-bounded set is tried with the best point's weights
(one evaluation). When it is decisive — its bound at most `SCREEN_RATIO` of the current
point's, and what it removes at least `SCREEN_SHARE` of the current loss, so that the samples
rather than the weights keep the planner from the demonstration; or its bound nearly zero
(`SCREEN_EXACT`), every demonstrated command one of its samples — the next CMA-ES run holds
that set fixed and searches the other parameters from their full step size; the next sweep
frees it again. The loss alone decides what is kept. Measured on planner-made demonstrations
(the identifiability test): all 48 draws tuned back (9 of 12 with the sweeps alone, 6 of 12
with plain CMA-ES). On human demonstrations the samples explain less of the loss and the screen
is rarely decisive: on the default demo it left the library as it was without it.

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
from vagn.tune.sample_sets import SAMPLE_SET, SampleSetBound

Progress = Callable[[int, float], None]  # (evaluations so far, best loss so far)

#: fractions of the budget after which every parameter is swept (see the module doc)
SWEEP_AT = (0.15, 0.5, 0.85)
SWEEP_ROUNDS = 2
#: points across each continuous parameter's box in a sweep (both bounds included)
SWEEP_GRID = 6
#: a screened sample set is held fixed when its bound is at most this share of the current
#: point's, and the bound it removes at least this share of the current loss (the samples, not
#: the weights, are then what keeps the planner from the demonstration)
SCREEN_RATIO, SCREEN_SHARE = 0.5, 0.25
#: ... or whatever that share, when its bound is at most this share of the current point's:
#: then (nearly) every demonstrated command is one of its samples
SCREEN_EXACT = 0.05
#: grid points over max_vel_x's and max_vel_theta's boxes in a screen (then refined locally)
SCREEN_GRID = 301
#: bounds this close to the least (absolute, or as a share of it) count as a tie, which the
#: smaller sample count wins
SCREEN_TIE, SCREEN_TIE_SHARE = 1e-4, 0.05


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


def new_strategy(x0: np.ndarray, sigma0: float, lower: np.ndarray, upper: np.ndarray,
                 integers: list[int], popsize: int, seed: int, maxfevals: int) -> Any:
    """A pycma optimizer in the boxes, with `CMA_stds` the boxes' widths (so `sigma0` is a
    fraction of each box), the integer parameters declared, seeded; numpy's global state is
    seeded too (cma's integer handling draws from it)."""
    import cma

    opts: dict[str, Any] = {
        "bounds": [np.asarray(lower).tolist(), np.asarray(upper).tolist()],
        "CMA_stds": np.maximum(np.asarray(upper) - np.asarray(lower), 1e-12).tolist(),
        "popsize": popsize, "seed": seed, "maxfevals": maxfevals,
        "verbose": -9, "verb_log": 0, "verb_disp": 0,
    }
    if integers:
        opts["integer_variables"] = list(integers)
    np.random.seed(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cma.CMAEvolutionStrategy(np.asarray(x0, dtype=np.float64).tolist(), sigma0, opts)


def strategy_state(es: Any) -> dict[str, Any]:
    """What a checkpoint keeps of a running optimizer: itself, and numpy's global random
    state (with integer variables cma draws from it, so the pickle alone would not continue
    identically)."""
    return {"es": es, "np_random": np.random.get_state()}


def resumed_strategy(state: dict[str, Any]) -> Any:
    """The optimizer of a checkpoint (`strategy_state`), ready to continue identically."""
    es = state["es"]
    # the pickle turned cma's sampler (bound to numpy's global RandomState) into a copy;
    # rebind it, so that sampling and the integer handling share one stream again
    es.opts["randn"] = np.random.randn
    if hasattr(es.sm, "randn"):
        es.sm.randn = np.random.randn
    np.random.set_state(state["np_random"])
    return es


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
    state = _load(checkpoint, fingerprint) if (resume and checkpoint is not None) else None
    if state is not None and state.get("done"):
        fit: ContextFit = state["fit"]
        if progress is not None:
            progress(fit.evaluations, fit.loss_tuned)
        return fit
    started = time.perf_counter()
    lower, upper = objective.lower, objective.upper

    bound = objective.sample_set_bound()

    def kept(fixed: dict[int, float]) -> list[int]:
        """The indices CMA-ES searches while `fixed` is held."""
        return [j for j in range(len(lower)) if j not in fixed]

    def start(x0: np.ndarray, sweeps: int, doublings: int, local: bool,
              fixed: dict[int, float]) -> Any:
        """A fresh optimizer over the parameters not in `fixed`, seeded by its restart number
        (sweeps + doublings); after cma stopped (IPOP) with a doubled population, after a
        scheduled sweep with half the step (unless a screened sample set is held fixed)."""
        keep = kept(fixed)
        integers = [keep.index(j) for j in objective.integer_indices if j in keep]
        step = sigma0 / 2 if local and not fixed else sigma0
        return new_strategy(x0[keep], step, lower[keep], upper[keep], integers,
                            popsize * 2 ** min(doublings, 3), seed + 7919 * (sweeps + doublings),
                            budget)

    def full(population: np.ndarray, fixed: dict[int, float]) -> np.ndarray:
        """Candidates in all free parameters, the fixed ones filled in."""
        if not fixed:
            return population
        out = np.empty((len(population), len(lower)))
        out[:, kept(fixed)] = population
        for j, v in fixed.items():
            out[:, j] = v
        return out

    if state is None:
        x0 = objective.start
        fixed: dict[int, float] = {}
        es = start(x0, 0, 0, False, fixed)
        loss0 = float(objective.losses(x0[None, :])[0])
        best_x, best_loss, evaluations, generations, elapsed = x0.copy(), loss0, 1, 0, 0.0
        doublings = sweeps = 0
    else:
        es = resumed_strategy(state)
        loss0, best_x, best_loss = state["loss0"], state["best_x"], state["best_loss"]
        evaluations, generations, elapsed = (
            state["evaluations"], state["generations"], state["elapsed"]
        )
        doublings, sweeps, fixed = state["doublings"], state["sweeps"], state["fixed"]
    if progress is not None:
        progress(evaluations, best_loss)

    def save() -> None:
        if checkpoint is not None:
            _save(checkpoint, {
                "fingerprint": fingerprint, "done": False, **strategy_state(es),
                "loss0": loss0, "best_x": best_x,
                "best_loss": best_loss, "evaluations": evaluations, "generations": generations,
                "doublings": doublings, "sweeps": sweeps, "fixed": fixed,
                "elapsed": elapsed + time.perf_counter() - started,
            })

    while evaluations < budget:
        scheduled = sweeps < len(SWEEP_AT) and evaluations >= SWEEP_AT[sweeps] * budget
        if scheduled or es.stop():
            # the loss is piecewise constant (the planner picks one of its samples), so cma's
            # flat-fitness and tolerance stops come early: sweep, then restart around the best
            sweeps += int(scheduled)
            doublings += int(not scheduled)
            best_x, best_loss, used = _sweep(objective, best_x, best_loss,
                                             budget - evaluations)
            evaluations += used
            screened, decisive = (_screen(objective, bound, best_x, best_loss)
                                  if bound is not None else ({}, False))
            x_start = best_x.copy()
            for j, v in screened.items():
                x_start[j] = v
            if screened and evaluations < budget:  # the screened set with the best weights
                loss = float(objective.losses(x_start[None, :])[0])
                evaluations += 1
                if loss < best_loss:
                    best_x, best_loss = x_start.copy(), loss
            fixed = screened if decisive else {}
            es = start(x_start if decisive else best_x, sweeps, doublings, scheduled, fixed)
            save()
            if progress is not None:
                progress(evaluations, best_loss)
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            asked = np.asarray(es.ask())
        population = full(asked, fixed)
        losses = objective.losses(population)
        if not np.all(np.isfinite(losses)):  # the objective guards this; never feed NaN
            raise VagnError("internal error: a non-finite loss reached CMA-ES")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            es.tell(list(asked), losses.tolist())
        evaluations += len(population)
        generations += 1
        k = int(np.argmin(losses))
        if losses[k] < best_loss:
            best_loss, best_x = float(losses[k]), population[k].copy()
        save()
        if progress is not None:
            progress(evaluations, best_loss)
    fit = ContextFit(
        values=objective.values(best_x), loss_default=loss0, loss_tuned=best_loss,
        evaluations=evaluations, generations=generations, restarts=sweeps + doublings, seed=seed,
        time_s=elapsed + time.perf_counter() - started,
    )
    if checkpoint is not None:
        _save(checkpoint, {"fingerprint": fingerprint, "done": True, "fit": fit})
    return fit


def _sweep(objective: ContextObjective, x: np.ndarray, loss: float,
           room: int) -> tuple[np.ndarray, float, int]:
    """Coordinate sweeps from `x` (integers first, widest box first; then the continuous
    parameters on a grid) within `room` evaluations: the best point, its loss, evaluations used."""
    lower, upper = objective.lower, objective.upper
    integers = objective.integer_indices
    order = sorted(integers, key=lambda j: lower[j] - upper[j])
    order += [j for j in range(len(lower)) if j not in integers]
    used = 0
    for _ in range(SWEEP_ROUNDS):
        improved = False
        for j in order:
            if j in integers:
                values = _integers_in(lower[j], upper[j])
                values = values[values != np.round(x[j])]
            else:
                values = np.linspace(lower[j], upper[j], SWEEP_GRID)
            if not 0 < len(values) <= room - used:
                continue
            candidates = np.repeat(x[None, :], len(values), axis=0)
            candidates[:, j] = values
            losses = objective.losses(candidates)
            used += len(candidates)
            k = int(np.argmin(losses))
            if losses[k] < loss:
                x, loss, improved = candidates[k].copy(), float(losses[k]), True
        if not improved:
            break
    return x, loss, used


def _integers_in(lower: float, upper: float) -> np.ndarray:
    """Every integer of a box (the values of vx_samples or vtheta_samples)."""
    return np.arange(np.ceil(lower), np.floor(upper) + 1)


def _screen(objective: ContextObjective, bound: SampleSetBound, x: np.ndarray,
            loss: float) -> tuple[dict[int, float], bool]:
    """The sample set with the least bound (see the module doc), as {index: value} of the free
    parameters ({} when it bounds no lower than x's), and whether it is decisive enough to
    hold fixed. Each pair — (max_vel_x, vx_samples) by the speeds' bound, (max_vel_theta,
    vtheta_samples) by the turn rates' — is screened over its whole box, the velocity on a grid
    refined around its best point."""
    lower, upper = objective.lower, objective.upper
    where = {n: objective.free.index(n) for n in SAMPLE_SET if n in objective.free}
    if not {"vx_samples", "vtheta_samples"} & set(where) or len(objective.free) - len(where) < 2:
        return {}, False  # nothing to screen, or too little left for CMA-ES to search
    start = objective.start_values
    current = [float(x[where[n]]) if n in where else float(start[n]) for n in SAMPLE_SET]

    def values(name: str) -> np.ndarray:
        if name not in where:
            return np.asarray([current[SAMPLE_SET.index(name)]])
        j = where[name]
        if j in objective.integer_indices:
            return _integers_in(lower[j], upper[j])
        return np.linspace(lower[j], upper[j], SCREEN_GRID)

    before = float(bound.bound(*current)[0])
    screened = list(current)
    for speed, count, pair_bound in ((0, 1, bound.bound_v), (2, 3, bound.bound_w)):
        # per count the best velocity on the grid, refined twice around it (a near-miss of
        # the right pair can bound worse than a wrong pair's best point), then the best pair
        grid, counts = values(SAMPLE_SET[speed]), values(SAMPLE_SET[count])
        b = pair_bound(np.repeat(grid, len(counts)), np.tile(counts, len(grid)))
        best_v = grid[np.argmin(b.reshape(len(grid), len(counts)), axis=0)]
        cell = (grid[-1] - grid[0]) / max(len(grid) - 1, 1)
        j = where.get(SAMPLE_SET[speed])
        for _refine in range(2):
            offsets = np.linspace(-cell, cell, 41)
            v = best_v[:, None] + offsets[None, :]
            if j is not None:
                v = np.clip(v, lower[j], upper[j])
            b = pair_bound(v.ravel(), np.repeat(counts, len(offsets))).reshape(v.shape)
            best_v = v[np.arange(len(counts)), np.argmin(b, axis=1)]
            cell /= 20
        # fewer samples where they do as well: more samples make a superset, which bounds as
        # low but lets the planner choose commands the demonstration never gave
        b = pair_bound(best_v, counts)
        k = int(np.flatnonzero(b <= b.min() + max(SCREEN_TIE, SCREEN_TIE_SHARE * b.min()))[0])
        screened[speed], screened[count] = float(best_v[k]), float(counts[k])
    after = float(bound.bound(*screened)[0])
    if not after < before:
        return {}, False
    decisive = after <= SCREEN_EXACT * before or (
        after <= SCREEN_RATIO * before and before - after >= SCREEN_SHARE * loss)
    return {where[n]: screened[SAMPLE_SET.index(n)] for n in where}, decisive


#: bumped when the checkpoint's contents change; an older checkpoint is not resumed from
CHECKPOINT_VERSION = 2


def _save(path: Path, state: dict[str, Any]) -> None:
    data = pickle.dumps({**state, "version": CHECKPOINT_VERSION})
    write_with(path, lambda tmp: tmp.write_bytes(data))


def _load(path: Path, fingerprint: str) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        state: dict[str, Any] = pickle.loads(path.read_bytes())
    except Exception:  # a checkpoint from another vagn or a damaged file: start this one afresh
        return None
    if not isinstance(state, dict) or state.get("version") != CHECKPOINT_VERSION:
        return None
    if state.get("fingerprint") != fingerprint:
        raise VagnError(
            f"{path}: this checkpoint belongs to another run (demo, segments, config, seed or "
            "budget differ); run without --resume to start afresh"
        )
    return state
