"""Automatic robust tuning: search a controller's settings on design plants over uncertain conditions, then
verify the result on plants the search never saw.

    from workbench import tune
    spec = tune.load("studies/robust_soft_speed.toml")
    history = tune.run(spec, "reports/robust_soft_speed", jobs=2)   # pandas DataFrame, one row per trial

``OUT`` then holds ``history.csv``, ``tuned.toml`` (the best settings), ``history.png``, ``pareto.png`` (with
weighed objectives), ``cases/`` (every design case, as a study keeps them: a killed run, rerun, continues where
it stopped), ``verification/`` (a study of the default and the tuned controller, with its own report) and
``report.md``/``report.html``. The file format is in :mod:`workbench.tune.spec`, the search in
:mod:`workbench.tune.search`, the objectives in :mod:`workbench.tune.objective`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from workbench.study.case_warnings import recording, reissue
from workbench.study.plan import plan
from workbench.study.runner import jsonable
from workbench.tune.evaluate import Evaluator, controller_entry, design_study
from workbench.tune.outputs import (history_figure, history_frame, map_figure, map_probabilities, pareto_figure,
                                    tuned_toml, verification_toml, write_history)
from workbench.tune.report import write_report
from workbench.tune.search import best_trial, search
from workbench.tune.spec import TuneSpec, load_tuning, with_trials

__all__ = ["load", "run", "TuneSpec", "with_trials", "default_start"]

load = load_tuning


def default_start(spec: TuneSpec) -> dict | None:
    """The default tuning's value of every searched setting (the controller built by its rules on the first
    design plant), if each lies in its range; None otherwise (the search then starts from its sampler's)."""
    from controllers import build_controller
    from workbench.sim.scenarios import with_reference_speed
    from workbench.study.plan import plant_of, scenario_of
    from workbench.threads import one_blas_thread

    p = spec.design[0]
    with one_blas_thread(), recording():  # (what building it raises, the default trial's design cases record)
        scenario = scenario_of(spec.scenarios[0], {})
        plant = plant_of({"kind": p.kind, "name": p.name, "overrides": list(p.overrides)}, scenario.phase, {})
        scenario = with_reference_speed(plant, scenario)
        config = build_controller(spec.controller, plant, scenario, dict(spec.fixed)).config()
    start = {}
    for r in spec.search:
        value = config.get(r.key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not r.low <= value <= r.high:
            return None
        if r.integer or r.step:
            return None  # (a rule's value is rarely on the search's lattice)
        start[r.key] = float(value)
    return start


def run(spec: TuneSpec, out, *, jobs: int | None = None, scheduler: str | None = None, progress: bool = True,
        verify: bool = True, command: str | None = None):
    """Search ``spec``'s settings into ``out``, write the tuned settings, figures, verification study and report;
    returns the history (pandas DataFrame, one row per trial). ``verify=False`` skips the verification study."""
    from workbench import study
    from workbench.study.runner import Workers

    plan(design_study(spec, (controller_entry(spec, "default", {}),)))  # a key no plant takes: ConfigError, now
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = jobs or os.cpu_count() or 1
    workers = Workers(jobs, scheduler) if jobs > 1 or scheduler else None
    try:
        evaluator = Evaluator(spec, out, workers)
        default = evaluator([{}])[0]
        history = search(spec.search, evaluator, spec.optimiser, len(spec.objective.names),
                         constraints=evaluator.constraint_names, start=default_start(spec),
                         on_batch=lambda h: write_history(out, h, spec), progress=progress, desc=spec.name)
    finally:
        if workers is not None:
            workers.close()
    raised = {message: len(ids) for message, ids in evaluator.raised.items()}
    chosen = best_trial(history)
    frame = history_frame(history, spec)
    figures = {"history": history_figure(history, spec, default, out / "history.png")}
    if len(spec.objective.names) > 1:
        figures["pareto"] = pareto_figure(history, spec, default, chosen, out / "pareto.png")
    verification = None
    if chosen is not None:
        value = chosen["evaluation"].values[0]
        (out / "tuned.toml").write_text(tuned_toml(spec, chosen["params"], [
            f"{spec.name}: trial {chosen['trial']} of {len(history)}, {spec.objective.label()} = {value:.6g} on "
            f"{', '.join(p.label for p in spec.design)}"
            + ("" if chosen["evaluation"].feasible else " (no trial met every constraint: the least violation)"),
            f"workbench simulate --set-file {out / 'tuned.toml'} ...; in a study: [[controllers]] tuned = \"PATH\""]))
        if verify:
            (out / "verification.toml").write_text(verification_toml(spec, chosen["params"]))
            vspec = study.load(out / "verification.toml")
            study.run(vspec, out / "verification", jobs=jobs, scheduler=scheduler, progress=progress,
                      command=f"workbench study run {out / 'verification.toml'} --out {out / 'verification'}")
            cases = study.collect(out / "verification")
            verification = map_probabilities(cases, spec.verdict.ssi)
            on = (spec.verify or spec.design)[0].label
            if (drawn := map_figure(cases, spec, on, out / "map.png")) is not None:
                figures["map"] = drawn
    summary = {"trials": len(history), "cases_run": evaluator.cases_run,
               "default": None if default.values is None else list(default.values), "default_error": default.error,
               "chosen": None if chosen is None else {"trial": chosen["trial"], "params": chosen["params"],
                                                      "values": list(chosen["evaluation"].values),
                                                      "feasible": chosen["evaluation"].feasible},
               "verification": verification}
    (out / "tune.json").write_text(json.dumps(summary, indent=1, default=jsonable))
    write_report(out, spec, frame, default, chosen, figures, verification,
                 command or f"workbench tune {spec.path} --out {out}", raised, len(evaluator.scored))
    reissue(f"{spec.name} (design)", raised, len(evaluator.scored))
    return frame
