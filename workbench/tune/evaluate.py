"""Scoring trials on the design plants: their cases through the study runner, their linearised loops through
:mod:`workbench.analysis.stability`.

Each trial is a controller of a study whose plants are the tuning file's design plants (the controller built
on the first, run on each), with its scenarios, grid and uncertainty. Cases are kept in ``OUT/cases`` under
their content ids, as a study keeps them: a trial whose settings were already run (a rerun after a kill, the
default tuning proposed again) costs nothing.
"""

from __future__ import annotations

import json
from pathlib import Path

from plants.validation import ConfigError
from workbench.study.case_warnings import recording
from workbench.study.plan import plan, plant_of, scenario_of
from workbench.study.runner import Workers, case_path, run
from workbench.study.spec import ControllerEntry, StudySpec
from workbench.threads import one_blas_thread
from workbench.tune.objective import margin_violations, metric_bounds, objective_values
from workbench.tune.search import Evaluation
from workbench.tune.spec import MARGINS, TuneSpec

__all__ = ["Evaluator", "design_study", "controller_entry"]


def controller_entry(spec: TuneSpec, label: str, settings: dict) -> ControllerEntry:
    """The tuned controller with ``settings`` on top of the file's fixed ones, built on the first design plant."""
    return ControllerEntry(label, spec.controller, spec.design[0].label, tuple(sorted({**dict(spec.fixed), **settings}.items())))


def design_study(spec: TuneSpec, controllers: tuple[ControllerEntry, ...]) -> StudySpec:
    """The study that runs ``controllers`` on the design plants (its cases are the trials' design cases)."""
    return StudySpec(spec.path, spec.name, spec.description, spec.design, controllers, spec.scenarios, spec.grid,
                     spec.duration, spec.window, spec.design[-1].label, spec.verdict, spec.uncertainty)


def _record(out: Path, case) -> dict:
    stored = json.loads(case_path(out, case.id).read_text())
    return {"plant": case.plant, "scenario": case.scenario, "grid": dict(case.grid), "status": stored["status"],
            "error": stored.get("error", ""), "metrics": stored.get("metrics", {}),
            "warnings": [w["message"] for w in stored.get("warnings", [])]}


class Evaluator:
    """``evaluator(settings_list) -> [Evaluation]`` for :func:`workbench.tune.search.search`: runs the trials'
    design cases into ``out`` on ``workers`` and checks their linearised loops."""

    def __init__(self, spec: TuneSpec, out, workers: Workers | None = None):
        self.spec, self.out, self.workers = spec, Path(out), workers
        self.bounds = {n: b for n, b in spec.constraints if n not in MARGINS}
        self.margins = {n: b for n, b in spec.constraints if n in MARGINS}
        self.cases_run = 0
        #: The design cases scored (their ids), and the cases raising each distinct warning (message: ids).
        self.scored: set[str] = set()
        self.raised: dict[str, set[str]] = {}

    @property
    def constraint_names(self) -> tuple[str, ...]:
        """The constraints every evaluation reports, in the file's order."""
        return tuple(n for n, _ in self.spec.constraints)

    def __call__(self, settings: list[dict]) -> list[Evaluation]:
        unique = list({json.dumps(s, sort_keys=True): s for s in settings}.values())  # (a batch may repeat one)
        labels = [f"trial-{i}" for i in range(len(unique))]
        study = design_study(self.spec, tuple(controller_entry(self.spec, lab, s) for lab, s in zip(labels, unique)))
        try:
            cases = plan(study)
        except ConfigError as exc:  # settings the controller refuses, named
            return [Evaluation(None, error=str(exc)) for _ in settings]
        counts = run(study, self.out, cases=cases, progress=False, workers=self.workers, jobs=1)
        self.cases_run += counts["ok"] + counts["failed"]
        by_label = {lab: [c for c in cases if c.controller == lab] for lab in labels}
        scored = {json.dumps(s, sort_keys=True): self._score(by_label[lab]) for lab, s in zip(labels, unique)}
        return [scored[json.dumps(s, sort_keys=True)] for s in settings]

    def _score(self, cases) -> Evaluation:
        records = [_record(self.out, c) for c in cases]
        for case, record in zip(cases, records):
            self._raised(case.id, record["warnings"])
        failed = [r for r in records if r["status"] != "ok"]
        details = {"cases": len(records)}
        if failed:
            return Evaluation(None, details=details, error=f"{len(failed)} of {len(records)} design cases failed; "
                                                           f"first: {failed[0]['plant']}, {failed[0]['error']}")
        try:
            values = objective_values(records, self.spec.objective, self.spec.verdict.ssi)
            bounds = metric_bounds(records, self.bounds)
            margins = margin_violations(self.stability(cases), self.margins) if self.margins else {}
        except (ValueError, ConfigError) as exc:
            return Evaluation(None, details=details, error=str(exc))
        limits = {**bounds, **margins}
        details.update({self.spec.objective.label(n): v for n, v in zip(self.spec.objective.names, values)})
        details.update({f"{n} (worst)" if n in bounds else f"{n} (least)": limits[n][0] for n in self.constraint_names})
        return Evaluation(values, {n: limits[n][1] for n in self.constraint_names}, details)

    def stability(self, cases) -> list[dict]:
        """The stability reports of a trial's controller on every design plant at the conditions of each of its
        design ``cases`` (scenario, grid point and uncertainty sample), linearised at the steady sliding state."""
        from controllers import build_controller
        from workbench.analysis.stability import stability_report
        from workbench.sim.scenarios import with_reference_speed

        reports = []
        with one_blas_thread():
            for case in cases:
                r = case.recipe
                with recording() as caught:  # (a plant's are its cases' already; anything else is added to them)
                    scenario = scenario_of(r["scenario"], r["scenario_overrides"])
                    plant = plant_of(r["plant"], scenario.phase, r["plant_overrides"])
                    base = plant_of(r["design"], scenario.phase, r["plant_overrides"])
                    at = with_reference_speed(plant, scenario)
                    controller = build_controller(r["controller"], plant, at, r["settings"], base)
                    reports.append(stability_report(plant, at, controller))
                self._raised(case.id, [message for _, message in caught])
        return reports

    def _raised(self, case_id: str, messages) -> None:
        self.scored.add(case_id)
        for message in messages:
            self.raised.setdefault(message, set()).add(case_id)



