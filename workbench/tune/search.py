"""The search loop: optuna's ask-and-tell over the searched settings, with any evaluator plugged in.

The loop proposes ``batch`` trials at a time, has them evaluated together (the study runner runs their cases in
parallel), and tells the results back in trial order. Given the seed and the evaluations, the proposals are
therefore the same on every run: a tuning run that is killed and rerun proposes the same trials again, and
the study runner, which keeps every finished case on disk, returns their results without recomputing them —
so the rerun continues where the killed one stopped and ends with the same result.

Samplers (:data:`~workbench.tune.spec.METHODS`): ``tpe`` (optuna's tree-structured Parzen estimator; several
objectives and constraints natively), ``cmaes`` (CMA-ES, one objective; a trial that violates a constraint is
told its objective plus 1 plus the sum of its violations), ``random``. An infinite objective (ssi of a bit that
never breaks free) is told as it is, except to CMA-ES, whose update it would break (there the trial counts as
failed). The first trial can be given (``start``): the tuner starts from the values the controller's rules give
on the first design plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from workbench.tune.objective import dominated
from workbench.tune.spec import Optimiser, Range

__all__ = ["Evaluation", "search", "best_trial", "pareto"]


@dataclass(frozen=True)
class Evaluation:
    """One trial's outcome: its objective ``values`` (None: it failed, ``error`` says why), its ``constraints``
    as violations (``<= 0`` where one holds) and the ``details`` its history row shows."""

    values: tuple[float, ...] | None
    constraints: dict = field(default_factory=dict)
    details: dict = field(default_factory=dict)
    error: str = ""

    @property
    def feasible(self) -> bool:
        """It completed and meets every constraint."""
        return self.values is not None and all(v <= 0.0 for v in self.constraints.values())


def _distribution(r: Range):
    from optuna.distributions import FloatDistribution, IntDistribution

    if r.integer:
        return IntDistribution(int(r.low), int(r.high), log=r.log, step=int(r.step or 1))
    return FloatDistribution(r.low, r.high, log=r.log, step=r.step)


def _sampler(optimiser: Optimiser):
    import optuna

    if optimiser.method == "tpe":  # (it reads the constraints each trial is given, Trial.set_constraint)
        return optuna.samplers.TPESampler(seed=optimiser.seed, n_startup_trials=min(10, max(2, optimiser.trials // 4)))
    if optimiser.method == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=optimiser.seed, warn_independent_sampling=False)
    return optuna.samplers.RandomSampler(seed=optimiser.seed)


def _told(evaluation: Evaluation, method: str) -> list[float]:
    values = list(evaluation.values)
    if method == "cmaes" and not evaluation.feasible:
        values[0] += 1.0 + sum(max(0.0, v) for v in evaluation.constraints.values())
    return values


def search(space: tuple[Range, ...], evaluate: Callable[[list[dict]], list[Evaluation]], optimiser: Optimiser,
           objectives: int, *, constraints: tuple[str, ...] = (), start: dict | None = None,
           on_batch: Callable[[list[dict]], None] | None = None, progress: bool = True, desc: str = "tune") -> list[dict]:
    """Search ``space`` with ``optimiser`` for ``objectives`` objectives (minimised), each batch of settings
    scored by ``evaluate``; returns the history, one dict per trial (``trial``, ``params``, ``evaluation``).
    ``constraints``: the names every evaluation reports; ``on_batch(history)`` after each batch."""
    import optuna
    from optuna.trial import TrialState
    from tqdm import tqdm

    if optimiser.method == "cmaes" and objectives > 1:
        raise ValueError("cmaes searches one objective; use tpe or random for several")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(directions=["minimize"] * objectives,
                                sampler=_sampler(optimiser))
    if start is not None:
        study.enqueue_trial(start)
    distributions = {r.key: _distribution(r) for r in space}
    history: list[dict] = []
    bar = tqdm(total=optimiser.trials, desc=desc, unit="trial", disable=not progress)
    try:
        while len(history) < optimiser.trials:
            asked = [study.ask(distributions) for _ in range(min(optimiser.batch, optimiser.trials - len(history)))]
            evaluations = evaluate([dict(t.params) for t in asked])
            for trial, evaluation in zip(asked, evaluations):
                if evaluation.values is None or any(map(math.isnan, evaluation.values)) or (
                        optimiser.method == "cmaes" and not all(map(math.isfinite, evaluation.values))):
                    study.tell(trial, state=TrialState.FAIL)
                else:
                    for name in constraints:
                        trial.set_constraint(name, evaluation.constraints[name])
                    study.tell(trial, _told(evaluation, optimiser.method))
                history.append({"trial": trial.number, "params": dict(trial.params), "evaluation": evaluation})
            best = best_trial(history)
            bar.update(len(asked))
            if best is not None:
                bar.set_postfix(best=f"{best['evaluation'].values[0]:.4g}", trial=best["trial"],
                                feasible=sum(h["evaluation"].feasible for h in history))
            if on_batch is not None:
                on_batch(history)
    finally:
        bar.close()
    return history


def best_trial(history: list[dict]) -> dict | None:
    """The trial with the least primary objective among those meeting every constraint (ties: the first); if none
    does, the completed one with the least total violation; None if none completed."""
    done = [h for h in history if h["evaluation"].values is not None]
    feasible = [h for h in done if h["evaluation"].feasible]
    if feasible:
        return min(feasible, key=lambda h: (h["evaluation"].values[0], h["trial"]))
    if done:
        return min(done, key=lambda h: (sum(max(0.0, v) for v in h["evaluation"].constraints.values()), h["trial"]))
    return None


def pareto(history: list[dict]) -> list[dict]:
    """The feasible trials no other feasible trial dominates in every objective."""
    feasible = [h for h in history if h["evaluation"].feasible]
    if not feasible:
        return []
    front = ~dominated(np.array([h["evaluation"].values for h in feasible]))
    return [h for h, keep in zip(feasible, front) if keep]
