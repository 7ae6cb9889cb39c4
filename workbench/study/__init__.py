"""The study API for scripts and notebooks: ``plan``, ``run``, ``collect``, ``report``.

    from workbench import study
    spec = study.load("studies/fidelity.toml")
    cases = study.plan(spec)            # the resolved cases, with their ids
    study.run(spec, "reports/fidelity", jobs=2)
    frame = study.collect("reports/fidelity")   # pandas DataFrame, one row per case
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from workbench.study.plan import Case, plan, reference_label
from workbench.study.reporting import collect, write_report
from workbench.study.runner import run as _run_cases
from workbench.study.spec import StudySpec, load_study

__all__ = ["load", "plan", "run", "collect", "report", "Case", "StudySpec"]

load = load_study
_SAVED = "study.toml"


def run(spec: StudySpec, out, *, jobs: int | None = None, scheduler: str | None = None, force: bool = False,
        progress: bool = True, command: str | None = None) -> dict:
    """Run the missing cases of ``spec`` into ``out`` and write the report; returns the counts and its path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    saved = out / _SAVED
    if Path(spec.path).resolve() != saved.resolve():
        shutil.copyfile(spec.path, saved)
    if command is None:
        command = " ".join(["workbench", *sys.argv[1:]])
    (out / "run.json").write_text(json.dumps({"study": str(Path(spec.path).resolve()), "command": command}))
    cases = plan(spec)
    counts = _run_cases(spec, out, jobs=jobs, scheduler=scheduler, force=force, progress=progress, cases=cases)
    counts["report"] = str(report(out, spec, cases))
    return counts


def report(out, spec: StudySpec | None = None, cases: list[Case] | None = None) -> Path:
    """(Re)write the report of the study in ``out`` from the results there now (of ``cases``, the study's plan,
    planned here if not given)."""
    out = Path(out)
    meta = json.loads((out / "run.json").read_text()) if (out / "run.json").is_file() else {}
    if spec is None:
        source = Path(meta.get("study", out / _SAVED))
        spec = load_study(source if source.is_file() else out / _SAVED)
    return write_report(spec, out, reference_label(spec), meta.get("command", "workbench study report " + str(out)),
                        cases)
