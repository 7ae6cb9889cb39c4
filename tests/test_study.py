"""The study runner (issue 6): the case product and its hashes, resuming a killed run, identical results
serially, on local processes and on a Dask cluster, failed cases recorded, validation errors."""

from __future__ import annotations

import ast
import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from workbench import study
from workbench.cli import main

STUDY = """
name = "tiny"
description = "two plants, two controllers, a 2 x 2 grid"
duration = {duration}
window = 5.0
scenarios = ["phase2-stick-slip"]

[[plants]]
name = "two-dof"

[[plants]]
name = "multi-dof"
set = {{ n_dof = {n_dof} }}

[[controllers]]
name = "open-loop"

[[controllers]]
name = "soft-speed"

[grid]
wob_kN = [60, 100]
omega_rpm = [80, 120]
"""


def _write(tmp_path: Path, duration=10.0, n_dof=10, name="tiny.toml") -> Path:
    path = tmp_path / name
    path.write_text(STUDY.format(duration=duration, n_dof=n_dof))
    return path


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted serial run: (study file, its cases.csv text)."""
    root = tmp_path_factory.mktemp("study")
    path = _write(root)
    study.run(study.load(path), root / "serial", jobs=1, progress=False)
    return path, (root / "serial" / "cases.csv").read_text()


def test_cases_are_the_product_with_stable_hashes(tmp_path):
    spec = study.load(_write(tmp_path))
    cases = study.plan(spec)
    expected = set(itertools.product(["two-dof", "multi-dof"], ["open-loop", "soft-speed"], [60, 100], [80, 120]))
    got = {(c.plant, c.controller, dict(c.grid)["wob_kN"], dict(c.grid)["omega_rpm"]) for c in cases}
    assert len(cases) == 16 and got == expected
    assert [c.id for c in study.plan(study.load(_write(tmp_path)))] == [c.id for c in cases]  # stable
    assert len({c.id for c in cases}) == 16
    longer = study.plan(study.load(_write(tmp_path, duration=11.0, name="longer.toml")))
    assert not {c.id for c in longer} & {c.id for c in cases}  # anything that changes a result changes the id
    wob = {dict(c.grid)["wob_kN"]: c.config["scenario"]["wob"] for c in cases}
    assert wob == {60: 60e3, 100: 100e3}  # grid values resolved into SI


def test_light_cases_are_batched_and_nmpc_cases_go_alone_first(tmp_path):
    from workbench.study.runner import MAX_BATCH, batches

    text = STUDY.format(duration=10.0, n_dof=10) + '\n[[controllers]]\nname = "nmpc"\ndesign = "two-dof"\n'
    (tmp_path / "mixed.toml").write_text(text)
    cases = study.plan(study.load(tmp_path / "mixed.toml"))
    nmpc = [c for c in cases if c.recipe["controller"] == "nmpc"]
    assert len(nmpc) == 8 and all(c.controller != "nmpc" for c in nmpc)  # labelled by design, not by name
    for jobs in (1, 2, 8):
        groups = batches(cases, jobs)
        assert [g for g in groups[:8]] == [[c] for c in nmpc]
        assert sorted(c.id for g in groups for c in g) == sorted(c.id for c in cases)  # each case once
        light = groups[8:]
        assert all(1 <= len(g) <= MAX_BATCH for g in light)
        assert len(light) >= min(16, 4 * jobs)  # 16 light cases: at least 4 batches per worker while they last


def test_jobs_and_dask_give_the_same_cases_csv(reference, tmp_path):
    from distributed import LocalCluster

    path, serial = reference
    study.run(study.load(path), tmp_path / "jobs2", jobs=2, progress=False)
    assert (tmp_path / "jobs2" / "cases.csv").read_text() == serial
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        study.run(study.load(path), tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert (tmp_path / "dask" / "cases.csv").read_text() == serial


@pytest.mark.timeout(120)
def test_a_dask_cluster_runs_as_many_cases_at_once_as_its_workers_have_threads():
    """The batches follow the cluster (3 threads here), not this machine's processes."""
    from distributed import LocalCluster

    from workbench.study.runner import Workers

    with LocalCluster(n_workers=1, threads_per_worker=3, processes=False, dashboard_address=None) as cluster:
        with Workers(1, cluster.scheduler_address) as workers:
            assert workers.jobs == 3


@pytest.mark.timeout(120)
@pytest.mark.parametrize("args, words", [
    (["--scheduler", "tcp://127.0.0.1:1"], ["scheduler = 'tcp://127.0.0.1:1'", "Timed out", "running Dask scheduler"]),
    (["--scheduler", "nonsense"], ["scheduler = 'nonsense'", "port", "tcp://HOST:8786"]),
    (["--jobs", "2", "--scheduler", "tcp://127.0.0.1:1"], ["--jobs 2 and --scheduler", "expected one of them"]),
])
def test_a_scheduler_that_does_not_answer_is_one_line_before_any_case_runs(args, words, tmp_path, capsys,
                                                                          monkeypatch):
    """(Nothing listens on port 1: the client retries until its timeout, here 2 s instead of 30.)"""
    from workbench.study import runner

    monkeypatch.setattr(runner, "SCHEDULER_TIMEOUT", 2.0)
    status = main(["study", "run", str(_write(tmp_path)), "--out", str(tmp_path / "out"), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1, err
    for word in words:
        assert word in err[0], (word, err[0])
    assert not (tmp_path / "out" / "cases").exists()


@pytest.mark.timeout(300)
def test_a_report_holds_only_its_study_files_cases(tmp_path):
    """The study file edited (one WOB of the grid dropped) and rerun into the same folder: nothing to compute, and
    its cases.csv is the one a fresh run of the edited file writes; the 8 results left from the first version are
    counted in the report, not shown."""
    first = _write(tmp_path)
    study.run(study.load(first), tmp_path / "out", jobs=1, progress=False)
    edited = tmp_path / "edited.toml"
    edited.write_text(first.read_text().replace("wob_kN = [60, 100]", "wob_kN = [60]"))
    counts = study.run(study.load(edited), tmp_path / "out", jobs=1, progress=False)
    study.run(study.load(edited), tmp_path / "fresh", jobs=1, progress=False)
    assert (counts["planned"], counts["skipped"]) == (8, 8)
    assert (tmp_path / "out" / "cases.csv").read_text() == (tmp_path / "fresh" / "cases.csv").read_text()
    assert len(list((tmp_path / "out" / "cases").iterdir())) == 16
    assert "8 other result(s)" in (tmp_path / "out" / "report.md").read_text()


def test_killed_run_resumes_with_only_the_missing_cases(tmp_path):
    path = _write(tmp_path, duration=60.0, n_dof=200)  # ~0.3 s per case: time to kill it mid-way
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "workbench", "study", "run", str(path), "--out", str(out),
                             "--jobs", "1"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "cases").glob("*/metrics.json"))) < 2:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = {p.parent.name for p in (out / "cases").glob("*/metrics.json")}
    assert 2 <= len(done) < 16, done
    counts = study.run(study.load(path), out, jobs=1, progress=False)
    assert counts["skipped"] == len(done) and counts["ok"] == 16 - len(done)
    assert not list((out / "cases").glob("*/*.tmp*"))
    full = tmp_path / "full"
    study.run(study.load(path), full, jobs=2, progress=False)
    assert (out / "cases.csv").read_text() == (full / "cases.csv").read_text()


def test_report_numbers_match_the_case_files(reference):
    """cases.csv and the report's mismatch table carry each case's metrics.json values."""
    import csv
    import json

    path, _ = reference
    out = path.parent / "serial"
    rows = list(csv.DictReader((out / "cases.csv").open()))
    report = (out / "report.md").read_text()
    for row in rows:
        metrics = json.loads((out / "cases" / row["id"] / "metrics.json").read_text())["metrics"]
        for name in ("ssi", "stick_fraction", "tracking_rms", "omega_bit_peak_ratio"):
            assert float(row[name]) == pytest.approx(metrics[name], rel=1e-9, abs=1e-12)
        grid = f"wob_kN={row['grid.wob_kN']}, omega_rpm={row['grid.omega_rpm']}"
        line = f"| {row['controller']} | {row['scenario']} | {grid} | {row['plant']} | {metrics['ssi']:.3f} |"
        assert line in report, line
    assert (out / "report.html").read_text().count("data:image/png;base64,") >= 2  # maps embedded


def test_cases_csv_carries_each_cases_whole_rig_verdict(reference, tmp_path):
    """One column per criterion and the verdict, as the verdict functions give them from each case's
    metrics.json; a study's [verdict] thresholds change them without recomputing a case."""
    import csv
    import json

    from workbench.analysis.verdict import CRITERIA, Thresholds, failures, verdict
    from workbench.study.findings import criterion_column

    path, _ = reference
    out = path.parent / "serial"
    rows = list(csv.DictReader((out / "cases.csv").open()))
    seen = set()
    for row in rows:
        metrics = json.loads((out / "cases" / row["id"] / "metrics.json").read_text())["metrics"]
        assert row["verdict"] == verdict(metrics)
        for c in CRITERIA:
            expected = "" if c.metric not in metrics else str(c.name in failures(metrics))
            assert row[criterion_column(c)] == expected, (c.name, row)
        seen.add(row["verdict"])
    assert len(seen) >= 3  # the tiny study's 5 s windows (10 s runs) fail different sets of criteria
    assert "pass" not in seen
    lenient = path.parent / "lenient.toml"
    limits = {c.metric: 1e9 for c in CRITERIA}
    lenient.write_text(path.read_text() + "\n[verdict]\n" + "".join(f"{k} = 1e9\n" for k in limits))
    spec = study.load(lenient)
    assert spec.verdict == Thresholds(**limits)
    copy = tmp_path / "copy"
    import shutil

    shutil.copytree(out / "cases", copy / "cases")
    study.report(copy, spec)
    judged = list(csv.DictReader((copy / "cases.csv").open()))
    assert all(r["verdict"] == "pass" for r in judged)
    report = (copy / "report.md").read_text()
    assert "## Verdict matrix" in report and "## Findings" in report and "| 1e+09 |" in report


def test_a_failing_case_is_recorded_and_the_rest_complete(tmp_path):
    path = tmp_path / "fails.toml"
    path.write_text("""
name = "fails"
duration = 5.0
window = 2.0
scenarios = ["phase2-stick-slip"]
[[plants]]
name = "two-dof"
[[plants]]
name = "two-dof"
label = "speed-driven"
set = { "top_drive.kind" = "speed" }
[[controllers]]
name = "soft-speed"
""")
    counts = study.run(study.load(path), tmp_path / "out", jobs=1, progress=False)
    assert counts == {**counts, "planned": 2, "ok": 1, "failed": 1}
    frame = study.collect(tmp_path / "out")
    failed = frame[frame.status == "failed"].iloc[0]
    assert failed.plant == "speed-driven" and "torque-commanded" in failed.error
    ok = frame[frame.status == "ok"].iloc[0]
    assert ok.plant == "two-dof" and ok.error == "" and all(np.isfinite([ok.ssi, ok.tracking_rms, ok.stick_fraction]))
    report = (tmp_path / "out" / "report.md").read_text()
    assert "Failed cases" in report and "speed-driven" in report



def test_a_failed_cases_error_of_several_lines_is_recorded_whole(monkeypatch, tmp_path):
    """A case failing with an error of several lines (CasADi's: where in CasADi first, the reason after) kept
    only the first line in cases.csv and the report; now all of it on one line (the traceback stays in the
    case's record)."""
    import workbench.sim.loop

    def failing(*args, **kwargs):
        raise RuntimeError("Error in Function::call for 'solver' [IpoptInterface] at .../function.cpp:1458:\n"
                           ".../nlpsol.cpp:620: Assertion \"x0.size1()==nx_\" failed")

    monkeypatch.setattr(workbench.sim.loop, "simulate", failing)
    path = tmp_path / "fails.toml"
    path.write_text('name = "fails"\nduration = 5.0\nwindow = 2.0\nscenarios = ["phase2-smooth"]\n'
                    '[[plants]]\nname = "two-dof"\n[[controllers]]\nname = "pi"\n')
    assert study.run(study.load(path), tmp_path / "out", jobs=1, progress=False)["failed"] == 1
    whole = ('RuntimeError: Error in Function::call for \'solver\' [IpoptInterface] at .../function.cpp:1458: '
             '.../nlpsol.cpp:620: Assertion "x0.size1()==nx_" failed')
    assert study.collect(tmp_path / "out").iloc[0].error == whole
    assert f"- two-dof / pi / phase2-smooth: {whole}" in (tmp_path / "out" / "report.md").read_text()


BAD = [
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi"}]\nspeed = 3\n',
     ["speed", "unknown key", "allowed"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof", colour = 1}]\ncontrollers = [{name = "pi"}]\n',
     ["plants[0]", "colour", "allowed"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pid"}]\n',
     ["controllers[0].name", "pid", "soft-speed"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi", design = "rig"}]\n',
     ["controllers[0].design", "rig", "two-dof"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = ["two-dof"]\ncontrollers = [{name = "pi"}]\n',
     ["plants[0] = 'two-dof'", "expected a table with keys from name, "]),
    ('name = "x"\nscenarios = ["nowhere"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi"}]\n',
     ["scenarios[0]", "nowhere"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi"}]\n'
     '[grid]\nbogus = [1, 2]\n', ["grid.bogus", "scenario key"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi"}]\n'
     'duration = 10.0\nwindow = 20.0\n', ["window", "20", "duration"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi"}]\n'
     'duration = 60.005\nwindow = 20.0\n', ["duration", "60.005", "whole multiple of the record interval 0.01 s"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi"}]\n'
     '[verdict]\nssi_max = 0.2\n', ["verdict", "ssi_max", "unknown key", "omega_td_oscillation"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi"}]\n'
     '[verdict]\nssi = -0.2\n', ["verdict.ssi", "-0.2", "> 0"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof", dt = 0}]\ncontrollers = [{name = "pi"}]\n',
     ["plants[0].dt", "0", "> 0"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi"}]\n'
     '[uncertainty]\nsamples = 8\nseed = 1\n[uncertainty.parameters]\n'
     '"friction.mu_static" = { distribution = "uniform", low = 0.5, high = 0.9 }\n'
     '"friction.mu_coulomb" = { distribution = "uniform", low = 0.4, high = 0.8 }\n',
     ["plants (two-dof) at uncertainty sample", "friction.mu_coulomb", "expected <= friction.mu_static",
      "every draw of [uncertainty.parameters]"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi"}]\n'
     '[grid]\nwob_kN = [50, 60, 50]\n', ["same configuration", "plant two-dof, controller pi, scenario phase2-smooth, "
                                         "wob_kN = 50;", "grid value once"]),
    # an unknown controller setting: at load, not as every case failing at its run
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\n'
     'controllers = [{name = "pi", set = { wob_kN = 80 }}]\n',
     ["controllers[0].set.wob_kN", "not a setting of 'pi'", "valid: dt, kp, ki"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\n'
     'controllers = [{name = "open-loop", set = { k = 3 }}]\n', ["controllers[0].set.k", "has no settings"]),
    # a setting no plant makes valid: at load too (a number in quotes ran as the number before, in every case)
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\n'
     'controllers = [{name = "pi", set = { kp = "3" }}]\n',
     ["controllers[0]: controller.kp = '3'", "expected a number, got text"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\n'
     'controllers = [{name = "nmpc", set = { scheme = "sqp-rti" }}]\n',
     ["controllers[0]: controller.scheme = 'sqp-rti'", "converged, rti"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\n'
     'controllers = [{name = "nmpc", set = { horizon = 0.01 }}]\n',
     ["controllers[0]: controller.horizon = 0.01", "shorter than the sample period"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\ncontrollers = [{name = "pi"}]\n'
     'duration = "60"\n', ["duration = '60'", "expected a number, got text"]),
    # periods the simulation step does not divide (every case of that controller on that plant failed in its loop)
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\n'
     'controllers = [{name = "soft-speed", set = { dt = 0.0015 }}]\n',
     ["controller 'soft-speed': controller.dt = 0.0015 s is not a whole multiple", "dt = 0.001 s of plant 'two-dof'"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}, {name = "two-dof", label = "coarse", '
     'dt = 0.002}]\ncontrollers = [{name = "soft-speed", set = { dt = 0.005 }}]\n',
     ["controller 'soft-speed': controller.dt = 0.005 s is not a whole multiple", "0.002 s of plant 'coarse'"]),
    # a step that does not divide the record interval (every case on that plant failed in its loop)
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof", dt = 0.003}]\n'
     'controllers = [{name = "open-loop"}]\n', ["plants[0].dt = 0.003 s", "divides the record interval 0.01 s"]),
    ('name = "x"\nscenarios = ["phase2-smooth"]\nplants = [{name = "two-dof"}]\n'
     'controllers = [{name = "nmpc", set = { drive_dt = 0.03 }}]\n',
     ["controllers[0]: controller.drive_dt = 0.03 s", "divides controller.dt = 0.05 s"]),
]


@pytest.mark.parametrize("text, words", BAD, ids=[w[0] for _, w in BAD])
def test_validation_errors_name_the_key_and_the_file(text, words, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    status = main(["study", "run", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1, err
    assert str(path) in err[0]
    for word in words:
        assert word in err[0], (word, err[0])
    assert not (tmp_path / "out" / "cases").exists()


def test_nmpc_cases_are_reproducible_across_processes(tmp_path):
    """An NMPC case near a stick–slip boundary amplifies last-digit differences (multithreaded BLAS gave
    ssi 0.083/0.092/0.095 for one case); with one BLAS thread per case serial and --jobs 2 agree exactly."""
    path = tmp_path / "nmpc.toml"
    path.write_text("""
name = "nmpc"
duration = 8.0
window = 4.0
scenarios = ["phase1-smooth", "phase2-stick-slip"]
[[plants]]
name = "two-dof"
[[plants]]
name = "rom"
label = "rom8"
set = { "rom.order" = 8, "rom.channels" = "torque" }
[[controllers]]
name = "nmpc"
design = "two-dof"
""")
    study.run(study.load(path), tmp_path / "serial", jobs=1, progress=False)
    study.run(study.load(path), tmp_path / "jobs2", jobs=2, progress=False)
    serial = (tmp_path / "serial" / "cases.csv").read_text()
    assert serial == (tmp_path / "jobs2" / "cases.csv").read_text()
    assert serial.count(",ok,") == 4


def test_one_blas_thread_reaches_every_blas_in_a_fresh_process():
    """Cases run on one BLAS thread; that must include CasADi's bundled OpenBLAS (IPOPT's MUMPS calls it, and
    threadpoolctl does not know its file name) and the BLAS that scipy and slycot load on first use."""
    code = ("from workbench.threads import one_blas_thread, blas_threads\n"
            "with one_blas_thread():\n    print(blas_threads())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "2"}).stdout
    threads = ast.literal_eval(out)  # the dict the child printed
    assert any(name.startswith("libcasadi-tp-openblas") for name in threads), threads
    assert len(threads) >= 3, threads  # numpy's, scipy's (or slycot's) and CasADi's
    assert set(threads.values()) == {1}, threads


@pytest.mark.timeout(120)
def test_the_command_line_runs_every_blas_on_one_thread_as_the_cases_do():
    """`workbench simulate` of a study's case gives the case's digits only on the case's single BLAS thread (on
    two, a 10 s NMPC run with the trust region rejected four steps at sample 7 that on one it takes): a command
    runs inside :func:`workbench.threads.one_blas_thread` even where BLAS would start two threads (`list`, which
    does no linear algebra, does not: tests/test_cli_errors.py keeps it from loading the numerical stack)."""
    code = ("import workbench.cli as cli\nfrom workbench.threads import blas_threads\n"
            "cli._cmd_linear = lambda args: print(blas_threads()) or 0\nraise SystemExit(cli.main(['linear']))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=100,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "2"}).stdout
    threads = ast.literal_eval(out)
    assert len(threads) >= 3 and set(threads.values()) == {1}, threads


def test_cases_computed_by_other_code_are_recomputed(reference, tmp_path):
    """Each case records the version and fingerprint of the code that computed it; a rerun
    recomputes a case whose fingerprint is not the current code's (as after an upgrade) and
    skips the others. Catches a runner that skips on the case file's existence alone."""
    import json

    from workbench.provenance import code_fingerprint
    from workbench.study.runner import case_path

    path, _ = reference
    out = tmp_path / "out"
    spec = study.load(path)
    study.run(spec, out, jobs=1, progress=False)
    cases = study.plan(spec)
    records = [json.loads(case_path(out, c.id).read_text()) for c in cases]
    assert {r["code_fingerprint"] for r in records} == {code_fingerprint()}
    assert all(r["workbench_version"] and r["versions"]["numba"] for r in records)
    old = case_path(out, cases[3].id)
    body = json.loads(old.read_text())
    body["code_fingerprint"], body["metrics"]["ssi"] = "0123456789abcdef", -1.0  # "older code", a wrong number
    old.write_text(json.dumps(body))
    counts = study.run(spec, out, jobs=1, progress=False)
    assert (counts["ok"], counts["stale"], counts["skipped"]) == (1, 1, len(cases) - 1)
    again = json.loads(old.read_text())
    assert again["code_fingerprint"] == code_fingerprint() and again["metrics"]["ssi"] == records[3]["metrics"]["ssi"]
    assert study.run(spec, out, jobs=1, progress=False)["skipped"] == len(cases)


def test_code_fingerprint_follows_the_source(tmp_path):
    """The fingerprint is of the package's source: a copy of the packages gives the same
    fingerprint, and one changed character in the kernel's source changes it."""
    import shutil

    root = Path(__file__).resolve().parents[1]
    for package in ("plants", "controllers", "workbench"):
        shutil.copytree(root / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    probe = [sys.executable, "-c", "from workbench.provenance import code_fingerprint; print(code_fingerprint())"]
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    same = subprocess.run(probe, cwd=tmp_path, env=env, capture_output=True, text=True, check=True).stdout
    kernel = tmp_path / "workbench" / "sim" / "kernel.py"
    kernel.write_text(kernel.read_text().replace("_QUICK_SPAN = 1e-4", "_QUICK_SPAN = 2e-4"))
    changed = subprocess.run(probe, cwd=tmp_path, env=env, capture_output=True, text=True, check=True).stdout
    from workbench.provenance import code_fingerprint

    assert same.strip() == code_fingerprint()
    assert changed.strip() != same.strip()


def test_a_plants_own_step_is_used_and_changes_only_its_cases(tmp_path):
    """``dt`` of a ``[[plants]]`` entry: that plant's cases run at it (the recorded step says so), their ids change, the
    other plant's cases keep theirs."""
    base = _write(tmp_path)
    stepped = tmp_path / "stepped.toml"
    stepped.write_text(base.read_text().replace('set = { n_dof = 10 }', 'set = { n_dof = 10 }\ndt = 5e-4'))
    before, after = study.plan(study.load(base)), study.plan(study.load(stepped))
    ids = {c.plant: set() for c in before}
    for c in before:
        ids[c.plant].add(c.id)
    new = {c.plant: set() for c in after}
    for c in after:
        new[c.plant].add(c.id)
    assert new["two-dof"] == ids["two-dof"] and not new["multi-dof"] & ids["multi-dof"]
    case = next(c for c in after if c.plant == "multi-dof" and c.controller == "soft-speed")
    from workbench.study.runner import _run_case

    record = _run_case({**case.recipe, "duration": 1.0, "window": 0.5})
    assert record["status"] == "ok", record.get("error")
    assert record["dt"] == 5e-4 and case.config["dt"] == 5e-4
    other = next(c for c in after if c.plant == "two-dof" and c.controller == "soft-speed")
    assert _run_case({**other.recipe, "duration": 1.0, "window": 0.5})["dt"] == 1e-3


def test_a_map_over_a_grid_with_a_third_axis_shows_the_worst_of_it():
    """A WOB × speed map of a grid that also varies the friction drew, at each point, only the last friction's
    ssi. It is the worst over the third axis (here the largest ssi over mu_static per point, by pandas)."""
    import pandas as pd

    from workbench.study.reporting import map_values

    rng = np.random.default_rng(5)
    rows = [{"grid.wob_kN": w, "grid.omega_rpm": o, "grid.friction.mu_static": m, "ssi": float(rng.uniform(0, 2))}
            for w, o, m in itertools.product([40, 80, 120], [60, 120], [0.6, 0.9])]
    cases = pd.DataFrame(rows)
    xs, ys, z = map_values(cases, "grid.omega_rpm", "grid.wob_kN", ["grid.friction.mu_static"])
    worst = cases.groupby(["grid.wob_kN", "grid.omega_rpm"]).ssi.max().unstack()
    assert list(xs) == [60, 120] and list(ys) == [40, 80, 120]
    assert np.array_equal(z, worst.to_numpy())
    # sampled: per (point, third-axis value) the fraction at or above the threshold, the worst of them
    cases["grid.sample"] = 0
    doubled = pd.concat([cases, cases.assign(**{"grid.sample": 1, "ssi": cases.ssi * 0.1})])
    _, _, p = map_values(doubled, "grid.omega_rpm", "grid.wob_kN", ["grid.friction.mu_static"], threshold=0.15)
    fraction = doubled.assign(hit=doubled.ssi >= 0.15).groupby(
        ["grid.wob_kN", "grid.omega_rpm", "grid.friction.mu_static"]).hit.mean()
    assert np.array_equal(p, fraction.groupby(level=[0, 1]).max().unstack().to_numpy())


def test_the_fatigue_figure_draws_every_case_of_a_plant_or_their_worst():
    """With a grid, the study's fatigue figure drew the last case of each plant alone. Now: one case, its line;
    several on the same stations, the worst per station, named so; several on different stations (a grid
    that changes the string), a line each, named by its grid point."""
    from workbench.study.reporting import fatigue_lines

    depth = np.array([10.0, 20.0, 30.0])
    a = {"depth": depth, "stress_range_max": np.array([5.0, 1.0, 3.0]), "damage_rate": np.array([1e-8, 0.0, 4e-9])}
    b = {"depth": depth, "stress_range_max": np.array([2.0, 6.0, 3.0]), "damage_rate": np.array([2e-8, 1e-9, 0.0])}
    longer = {**b, "depth": np.array([10.0, 25.0, 40.0])}
    lines = fatigue_lines({"p": [("wob_kN = 40", a)], "q": [("wob_kN = 40", a), ("wob_kN = 60", b)],
                           "r": [("string.length = 30", a), ("string.length = 40", longer)]})
    assert set(lines) == {"p", "q: worst of 2 cases", "r: string.length = 30", "r: string.length = 40"}
    assert lines["p"] is a and lines["r: string.length = 40"] is longer
    worst = lines["q: worst of 2 cases"]
    assert np.array_equal(worst["stress_range_max"], [5.0, 6.0, 3.0])
    assert np.array_equal(worst["damage_rate"], [2e-8, 1e-9, 4e-9]) and np.array_equal(worst["depth"], depth)
