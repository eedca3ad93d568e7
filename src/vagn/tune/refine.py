"""CMA-ES refinement of one context's set with the closed-loop objective
(`vagn.tune.closed_loop`), and the selection of the final set on the held-out starts.

The search starts from Eq. 1's optimum (evaluated first), in the same boxes and with the same
integer handling as Eq. 1's search (`vagn.tune.cmaes.new_strategy`), `sigma0` of each box's
width, `popsize` candidates a generation, until `budget` candidates were driven; when cma
stops early it restarts around the best point with a doubled population (IPOP). Every
candidate is driven from the context's training starts. No sweeps or sample-set screens: they
serve Eq. 1's needles, and each costs a dozen closed-loop drives.

Selection: the `finalists` best sets of the search (of distinct training losses) and Eq. 1's
set are driven from
the held-out starts; the one with the least held-out loss is the context's set (ties: the
lesser training loss). Without held-out starts the best training loss wins (`vagn tune`
never refines such a context: it keeps its Eq. 1 set, flagged). Both
losses of both the chosen set and Eq. 1's are recorded. Since collisions weigh more than any
other term, a set that collides on a start never wins over one that does not.

Checkpoints and `--resume` work as for Eq. 1: the optimizer, numpy's global random state, the
archive of the best sets and the counts are pickled after every generation; a resumed run asks
the same populations and ends with the same result.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vagn.errors import VagnError
from vagn.tune.closed_loop import CandidateScore, ClosedLoopObjective
from vagn.tune.cmaes import _load, _save, new_strategy, resumed_strategy, strategy_state

Progress = Callable[[int, float], None]  # (candidates so far, best training loss so far)
ARCHIVE = 64  #: the best sets kept for the finalists (some share a training loss)


@dataclass(frozen=True)
class RefineFit:
    values: dict[str, float | int]  #: the chosen set
    chosen: str  #: "refined" or "eq1" (Eq. 1's set won on the held-out starts)
    eq1_train: CandidateScore
    eq1_holdout: CandidateScore | None
    train: CandidateScore  #: the chosen set's
    holdout: CandidateScore | None
    finalists: tuple[tuple[float, float | None], ...]  #: (training, held-out) loss of each
    #: finalist of the search, best training loss first (Eq. 1's set not among them)
    starts: int
    held_out: int
    cycles: int  #: control cycles driven, all rollouts of all candidates
    evaluations: int
    generations: int
    restarts: int
    seed: int
    time_s: float

    def record(self, eq1_values: dict[str, float | int]) -> dict[str, Any]:
        """The library's `fit.closed_loop` entry."""
        return {
            "chosen": self.chosen, "starts": self.starts, "held_out": self.held_out,
            "evaluations": self.evaluations, "generations": self.generations,
            "cycles": self.cycles,
            "restarts": self.restarts, "seed": self.seed,
            "train_eq1": self.eq1_train.summary(), "train_refined": self.train.summary(),
            **({"holdout_eq1": self.eq1_holdout.summary()} if self.eq1_holdout else {}),
            **({"holdout_refined": self.holdout.summary()} if self.holdout else {}),
            "finalists": [{"train": round(a, 6), "holdout": None if b is None else round(b, 6)}
                          for a, b in self.finalists],
            "eq1_parameters": dict(eq1_values),
        }


def refine(objective: ClosedLoopObjective, *, budget: int, popsize: int, sigma0: float,
           seed: int, finalists: int, checkpoint: Path | None = None, resume: bool = False,
           fingerprint: str = "", progress: Progress | None = None) -> RefineFit:
    """Refine one context (see the module doc)."""
    state = _load(checkpoint, fingerprint) if (resume and checkpoint is not None) else None
    if state is not None and state.get("done"):
        fit: RefineFit = state["fit"]
        if progress is not None:
            progress(fit.evaluations, fit.train.loss)
        return fit
    started = time.perf_counter()
    lower, upper, ints = objective.lower, objective.upper, objective.integer_indices
    if not objective.training:
        raise VagnError("internal error: a refinement without training starts")

    def key(x: np.ndarray) -> tuple[float, ...]:
        values = objective.values(x)
        return tuple(float(values[n]) for n in objective.free)

    if state is None:
        x0 = objective.start
        eq1 = objective.score(x0, objective.training)
        archive: dict[tuple[float, ...], tuple[float, np.ndarray, CandidateScore]] = {
            key(x0): (eq1.loss, x0, eq1)}
        best_x, best_loss = x0.copy(), eq1.loss
        evaluations, generations, doublings, elapsed = 1, 0, 0, 0.0
        cycles = _cycles([eq1])
        es = new_strategy(x0, sigma0, lower, upper, ints, popsize, seed, budget)
    else:
        es = resumed_strategy(state)
        eq1, archive = state["eq1"], state["archive"]
        best_x, best_loss = state["best_x"], state["best_loss"]
        evaluations, generations = state["evaluations"], state["generations"]
        doublings, elapsed = state["doublings"], state["elapsed"]
        cycles = state["cycles"]
    if progress is not None:
        progress(evaluations, best_loss)

    while evaluations < budget:
        if es.stop():
            doublings += 1
            es = new_strategy(best_x, sigma0, lower, upper, ints,
                              popsize * 2 ** min(doublings, 3), seed + 7919 * doublings,
                              budget - evaluations)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            asked = np.asarray(es.ask())
        scores = objective.scores(asked)
        losses = np.array([sc.loss for sc in scores])
        cycles += _cycles(scores)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            es.tell(list(asked), losses.tolist())
        evaluations += len(asked)
        generations += 1
        for x, sc in zip(asked, scores):
            k = key(x)
            if k not in archive or sc.loss < archive[k][0]:
                archive[k] = (sc.loss, x.copy(), sc)
        archive = dict(sorted(archive.items(), key=lambda kv: kv[1][0])[:ARCHIVE])
        j = int(np.argmin(losses))
        if losses[j] < best_loss:
            best_x, best_loss = asked[j].copy(), float(losses[j])
        if checkpoint is not None:
            _save(checkpoint, {
                "fingerprint": fingerprint, "done": False, **strategy_state(es),
                "eq1": eq1, "archive": archive,
                "best_x": best_x, "best_loss": best_loss, "evaluations": evaluations,
                "generations": generations, "doublings": doublings, "cycles": cycles,
                "elapsed": elapsed + time.perf_counter() - started})
        if progress is not None:
            progress(evaluations, best_loss)

    x0 = objective.start
    # the finalists: the best sets that drive differently (sets whose training losses are
    # equal are, the loss being piecewise constant, nearly always the same drive)
    candidates: list[np.ndarray] = []
    seen = {round(eq1.loss, 9)}
    for loss, x, _ in sorted(archive.values(), key=lambda v: v[0]):
        if len(candidates) < finalists and round(loss, 9) not in seen:
            candidates.append(x)
            seen.add(round(loss, 9))
    held = objective.held_out
    train_of = {k: sc for k, (_, _, sc) in archive.items()}
    train_of[key(x0)] = eq1
    if held:
        holdout_of = {key(x): objective.score(x, held) for x in [x0, *candidates]}
        order = sorted([x0, *candidates],
                       key=lambda x: (holdout_of[key(x)].loss, train_of[key(x)].loss))
    else:
        holdout_of = {}
        order = sorted([x0, *candidates], key=lambda x: train_of[key(x)].loss)
    chosen = order[0]
    fit = RefineFit(
        values=objective.values(chosen),
        chosen="eq1" if key(chosen) == key(x0) else "refined",
        eq1_train=eq1, eq1_holdout=holdout_of.get(key(x0)),
        train=train_of[key(chosen)], holdout=holdout_of.get(key(chosen)),
        finalists=tuple((train_of[key(x)].loss,
                         holdout_of[key(x)].loss if key(x) in holdout_of else None)
                        for x in candidates),
        starts=len(objective.starts), held_out=len(held), cycles=cycles + _cycles(
            list(holdout_of.values())), evaluations=evaluations,
        generations=generations, restarts=doublings, seed=seed,
        time_s=elapsed + time.perf_counter() - started)
    if checkpoint is not None:
        _save(checkpoint, {"fingerprint": fingerprint, "done": True, "fit": fit})
    return fit


def _cycles(scores: list[CandidateScore]) -> int:
    return sum(r.steps for sc in scores for r in sc.rollouts)
