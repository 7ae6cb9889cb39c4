"""Running a study's cases: in this process, on local processes, or on a Dask cluster.

Each finished case is written at once to ``OUT/cases/<id>/metrics.json`` through a
temporary file and an atomic rename, so an interrupted run leaves only whole
results. Each result records the workbench version, the fingerprint of the code
that computed it and the numerical stack (:mod:`workbench.provenance`), and the warnings the case raised
(:mod:`workbench.study.case_warnings`: kept with the case, not printed by the worker that ran it). A rerun
skips the cases whose file exists and was computed by the current code (light cases go to a worker
in small batches, :func:`batches`; each is still written as soon as its batch returns); a case
computed by other code (an upgrade, a fix in the kernel) is recomputed and counted
as ``stale``; ``force`` recomputes every case. A case that raises is recorded as
failed, with its error, and the others go on. Results do not depend on where a case ran.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from pathlib import Path

import numpy as np

from plants.validation import ConfigError, one_line
from workbench.study.case_warnings import recorded, recording
from workbench.study.plan import Case, plan, plant_of, scenario_of
from workbench.study.spec import StudySpec

__all__ = ["run_case", "run_cases", "batches", "run", "case_path", "Workers", "jsonable", "SERIES_INTERVAL",
           "MAX_BATCH"]

#: Sampling of the time histories kept for the report's overlays [s].
SERIES_INTERVAL = 0.1
_SERIES = ("omega_bit", "omega_td", "torque_surface")
#: Most light cases per worker call (a batch in flight when a run is interrupted is recomputed).
MAX_BATCH = 16
#: How long [s] to wait for a Dask scheduler to answer before calling its address wrong.
SCHEDULER_TIMEOUT = 30.0


def case_path(out: Path, case_id: str) -> Path:
    """Where case ``case_id``'s result is: its metrics, resolved configuration and time histories."""
    return Path(out) / "cases" / case_id / "metrics.json"


def run_case(recipe: dict) -> dict:
    """Simulate one case from its recipe; never raises (a failure is returned as a record).

    Linear algebra runs on one thread (:mod:`workbench.threads` says why), so a case gives the
    same numbers wherever and after whatever it runs; the parallelism is across cases.
    """
    from workbench.provenance import provenance
    from workbench.threads import one_blas_thread

    with one_blas_thread(), recording() as caught:
        record = _run_case(recipe)
    return {**record, "warnings": recorded(caught), **provenance()}  # the code that ran the case, wherever it ran


def run_cases(recipes: list[dict]) -> list[dict]:
    """:func:`run_case` for each recipe in turn: one worker call for a batch of light cases."""
    return [run_case(recipe) for recipe in recipes]


def batches(cases: list[Case], jobs: int) -> list[list[Case]]:
    """The cases in worker calls: each NMPC case alone (seconds to minutes each), first; the others (tens of
    milliseconds each on a small plant) in batches of up to :data:`MAX_BATCH`, at least 4 per worker so
    the load stays balanced."""
    heavy = [[c] for c in cases if c.recipe["controller"] == "nmpc"]  # (c.controller is the study's label)
    light = [c for c in cases if c.recipe["controller"] != "nmpc"]
    size = max(1, min(MAX_BATCH, len(light) // (4 * jobs)))
    return heavy + [light[i:i + size] for i in range(0, len(light), size)]


def _run_case(recipe: dict) -> dict:
    from controllers import build_controller
    from workbench.analysis.fatigue import damage_rates
    from workbench.analysis.metrics import all_metrics
    from workbench.sim.loop import simulate
    from workbench.sim.scenarios import with_reference_speed

    start = time.perf_counter()
    try:
        scenario = scenario_of(recipe["scenario"], recipe["scenario_overrides"])
        plant = plant_of(recipe["plant"], scenario.phase, recipe["plant_overrides"])
        design = plant_of(recipe["design"], scenario.phase, recipe["plant_overrides"]) if recipe["design"] else None
        scenario = with_reference_speed(plant, scenario)
        controller = build_controller(recipe["controller"], plant, scenario, recipe["settings"], design)
        step = {} if recipe.get("dt") is None else {"dt": recipe["dt"]}
        result = simulate(plant, scenario, controller, duration=recipe["duration"], **step)
        every = max(1, round(SERIES_INTERVAL / (result.t[1] - result.t[0])))
        series = {"t": result.t[::every].tolist(), **{k: result[k][::every].tolist() for k in _SERIES}}
        rates = damage_rates(result, recipe["window"])
        metrics = all_metrics(result, recipe["window"], rates)
        fatigue = None if rates is None else {k: np.asarray(v).tolist() for k, v in rates.items()}
        return {"status": "ok", "metrics": metrics, "fatigue": fatigue, "diagnostics": result.diagnostics,
                "loop": result.config["simulation"]["loop"], "dt": result.config["simulation"]["dt"],
                "numerics": result.config["simulation"]["numerics"],
                "omega_d": scenario.omega_d,
                "omega_d_source": scenario.omega_d_source, "series": series,
                "wall_time": time.perf_counter() - start}
    except Exception as error:  # noqa: BLE001 - a failed case is recorded and the study goes on
        return {"status": "failed", "error": f"{type(error).__name__}: {one_line(error)}",
                "traceback": traceback.format_exc(), "wall_time": time.perf_counter() - start}


def _write(out: Path, case: Case, record: dict) -> None:
    path = case_path(out, case.id)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = {"id": case.id, "plant": case.plant, "controller": case.controller, "design": case.design,
            "scenario": case.scenario, "grid": dict(case.grid), "config": case.config, **record}
    tmp = path.with_name(f"{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(body, default=jsonable))
    os.replace(tmp, path)  # atomic: a reader sees the old state or the whole file


def _computed_by(out: Path, case_id: str) -> str | None:
    """The code fingerprint of case ``case_id``'s stored result ("" if it has none), None if there is none."""
    path = case_path(out, case_id)
    if not path.is_file():
        return None
    try:
        return str(json.loads(path.read_text()).get("code_fingerprint", ""))
    except (OSError, ValueError):  # unreadable: recompute it
        return ""


def jsonable(value):
    """``json.dumps``'s ``default``: numpy numbers as Python numbers, anything else as its text."""
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)


class Workers:
    """Where cases run: ``jobs`` local processes, or the Dask cluster at ``scheduler``; kept open for several
    :func:`run` calls (a tuning run's batches) with ``with Workers(...) as workers``, so that the workers' plant
    caches and compiled kernels serve every batch."""

    def __init__(self, jobs: int, scheduler: str | None = None):
        if scheduler:
            from distributed import Client, as_completed

            try:
                client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
            except (OSError, ValueError, TypeError) as exc:  # no scheduler answers there; not an address
                raise ConfigError(f"scheduler = {scheduler!r}: {exc}; expected the address of a running Dask "
                                  "scheduler, e.g. tcp://HOST:8786 (as `dask scheduler` prints it)") from None
            self.submit = lambda fn, arg: client.submit(fn, arg, pure=False)
            self.as_completed, self.close = as_completed, client.close
            jobs = max(1, sum(client.nthreads().values()))  # the cluster's, for the batches
        else:
            from concurrent.futures import ProcessPoolExecutor, as_completed

            pool = ProcessPoolExecutor(jobs)
            self.submit, self.as_completed = pool.submit, as_completed
            self.close = lambda: pool.shutdown(cancel_futures=True)
        #: How many cases run at once: the local processes, or the cluster's worker threads when it connected.
        self.jobs = jobs

    def __enter__(self) -> "Workers":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run(spec: StudySpec, out, *, jobs: int | None = None, scheduler: str | None = None, force: bool = False,
        progress: bool = True, cases: list[Case] | None = None, workers: Workers | None = None) -> dict:
    """Run the study's cases not yet done into ``out``; returns counts {planned, skipped, stale, ok, failed, warned}
    (warned: the cases run now that raised warnings, :mod:`workbench.study.case_warnings`).
    ``workers``: open :class:`Workers` to run them on (default: opened for this run, unless ``jobs`` is 1)."""
    from tqdm import tqdm

    out = Path(out)
    cases = plan(spec) if cases is None else cases
    for stale in (out / "cases").glob("*/*.tmp*") if (out / "cases").is_dir() else ():
        stale.unlink()  # a temporary file of a killed run: never a result
    from workbench.provenance import code_fingerprint

    current = code_fingerprint()
    by = {c.id: _computed_by(out, c.id) for c in cases}
    stale = [c for c in cases if not force and by[c.id] not in (None, current)]
    todo = [c for c in cases if force or by[c.id] != current]
    counts = {"planned": len(cases), "skipped": len(cases) - len(todo), "stale": len(stale), "ok": 0, "failed": 0,
              "warned": 0}
    jobs = workers.jobs if workers is not None else jobs or os.cpu_count() or 1
    own = workers is None and bool(todo) and (jobs > 1 or bool(scheduler))
    if own:  # before the progress bar: a scheduler that does not answer is an error of the command's input
        workers = Workers(jobs, scheduler)
    bar = tqdm(total=len(todo), desc=spec.name, unit="case", disable=not progress)
    bar.set_postfix(failed=0, warned=0, skipped=counts["skipped"])

    def finished(case, record):
        _write(out, case, record)
        counts["ok" if record["status"] == "ok" else "failed"] += 1
        counts["warned"] += bool(record["warnings"])
        bar.set_postfix(failed=counts["failed"], warned=counts["warned"], skipped=counts["skipped"])
        bar.update()

    try:
        if workers is None:
            for case in todo:
                finished(case, run_case(case.recipe))
        elif todo:
            futures = {workers.submit(run_cases, [c.recipe for c in batch]): batch
                       for batch in batches(todo, workers.jobs)}
            for future in workers.as_completed(list(futures)):
                for case, record in zip(futures[future], future.result()):
                    finished(case, record)
    finally:
        bar.close()
        if own:
            workers.close()
    return counts
