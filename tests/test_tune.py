"""The robust tuner (workbench/tune): its measures against hand-computed values, the search finding the
known optimum of an analytic constrained problem through the tuner's own loop, a real tuning that beats the
default rules while meeting its constraints (margins re-checked by `workbench stability`), a SIGKILLed run
that continues to the uninterrupted result, and bad input in one line."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from workbench import study, tune
from workbench.tune.objective import dominated, margin_violations, measure, point_probabilities
from workbench.tune.search import Evaluation, best_trial, pareto, search
from workbench.tune.spec import Optimiser, Range

TUNING = """
name = "soft-speed-two-dof"
description = "soft-speed on the 2-DOF in phase-1 stick-slip over uncertain friction and WOB"
controller = "soft-speed"
duration = 40.0
window = 20.0
scenarios = ["phase1-stick-slip"]

[[design]]
name = "two-dof"

[uncertainty]
samples = 4
seed = 1
[uncertainty.parameters]
"friction.mu_static" = { distribution = "uniform", low = 0.7, high = 0.9 }
wob_kN = { distribution = "uniform", low = 40, high = 70 }

[search]
k = { low = 1.0, high = 12.0, log = true }
f_t = { low = 0.05, high = 1.0, log = true }

[optimiser]
trials = 12
batch = 2
seed = 0

[objective]
measure = "cvar"
alpha = 0.5
weigh = ["tracking_rms_relative"]

[constraints]
gain_margin = 2.0
phase_margin_deg = 30.0
"""


def _write(tmp_path, text=TUNING, name="tune.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_measures_are_the_worst_the_mean_and_the_mean_of_the_worst_tail():
    values = [3.0, 1.0, 5.0, 2.0, 4.0]
    assert measure(values, "worst") == 5.0
    assert measure(values, "mean") == 3.0
    assert measure(values, "cvar", 0.4) == 4.5  # the worst 2 of 5
    assert measure(values, "cvar", 0.3) == 4.5  # ⌈1.5⌉ = 2
    assert measure(values, "cvar", 0.2) == 5.0
    assert measure(values, "cvar", 1.0) == 3.0
    with pytest.raises(ValueError, match="NaN"):
        measure([1.0, math.nan], "mean")


def test_the_probability_is_per_design_point_over_its_samples():
    cases = [{"plant": "p", "scenario": "s", "grid": {"omega_rpm": rpm, "sample": i}, "metrics": {"ssi": ssi}}
             for rpm, ssis in ((60, (0.2, 0.1, 0.15, 0.0)), (90, (0.0, 0.0, 0.01, 0.3))) for i, ssi in enumerate(ssis)]
    assert point_probabilities(cases, 0.15) == {("p", "s", (("omega_rpm", 60),)): 0.5, ("p", "s", (("omega_rpm", 90),)): 0.25}


def test_margins_violate_by_the_ratio_and_an_unstable_loop_by_its_spectral_radius():
    reports = [{"stable": True, "spectral_radius": 0.9, "gain_margin": 4.0, "phase_margin": 60.0},
               {"stable": True, "spectral_radius": 0.9, "gain_margin": None, "phase_margin": 15.0}]
    got = margin_violations(reports, {"gain_margin": 2.0, "phase_margin_deg": 30.0})
    assert got["gain_margin"] == (4.0, -0.5)  # the other is infinite (-1)
    assert got["phase_margin_deg"] == (15.0, 1.0)
    unstable = [{"stable": False, "spectral_radius": 1.02, "gain_margin": 3.0, "phase_margin": 40.0}]
    assert margin_violations(unstable, {"gain_margin": 2.0})["gain_margin"][1] == 1.02


def test_the_pareto_front_is_the_feasible_non_dominated_trials():
    points = np.array([[1.0, 4.0], [2.0, 2.0], [3.0, 3.0], [4.0, 1.0], [2.0, 2.0]])
    assert dominated(points).tolist() == [False, False, True, False, False]
    history = [{"trial": i, "params": {}, "evaluation": Evaluation(tuple(p), {"c": -1.0 if i != 0 else 1.0})}
               for i, p in enumerate(points)]
    assert [h["trial"] for h in pareto(history)] == [1, 3, 4]  # trial 0 is infeasible
    assert best_trial(history)["trial"] == 1  # least primary among the feasible, the first of a tie


def _analytic(batch):
    """(x − 2)² + (ln y − ln 0.5)² + (z − 3)² subject to x + z <= 4: the optimum x = 1.5, y = 0.5, z = 2.5, value 0.5."""
    return [Evaluation(((p["x"] - 2.0) ** 2 + (math.log(p["y"]) - math.log(0.5)) ** 2 + (p["z"] - 3.0) ** 2,),
                       {"sum": p["x"] + p["z"] - 4.0}) for p in batch]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_search_finds_the_known_optimum_of_a_constrained_analytic_objective(seed):
    """Through the tuner's own loop (batches, constraints), TPE at 200 trials. Measured (seeds 0–4): the gap
    to the optimum 0.031–0.128 and the point within 0.19 (x), 0.20 (z) and 0.29 (ln y) of it; random search at
    the same budget leaves gaps of 0.32–1.69. The bounds below are about 1.5× the measured worst."""
    space = (Range("x", 0.0, 4.0), Range("y", 0.05, 5.0, log=True), Range("z", 0.0, 10.0))
    history = search(space, _analytic, Optimiser("tpe", 200, 2, seed), 1, constraints=("sum",), progress=False)
    best = best_trial(history)
    p = best["params"]
    assert best["evaluation"].feasible and p["x"] + p["z"] <= 4.0
    assert best["evaluation"].values[0] - 0.5 < 0.2
    assert abs(p["x"] - 1.5) < 0.3 and abs(p["z"] - 2.5) < 0.3 and abs(math.log(p["y"] / 0.5)) < 0.45
    # the constraint steers the search: of trials 100-199, 36-40 violate it (seeds 0-4); with the violations not
    # told to the sampler, 90-96 did
    assert sum(not h["evaluation"].feasible for h in history[100:]) <= 55


@pytest.mark.timeout(300)
def test_a_real_tuning_beats_the_rules_and_meets_every_constraint(tmp_path):
    """Soft-speed on the 2-DOF in phase-1 stick-slip: the rules (k = 4, f_t the first torsional frequency) leave
    a phase margin of 13.8° and stick-slip in every sample. The tuned settings must do better on the objective,
    meet both margins at every sample's friction and WOB — checked again by `workbench stability` on the file the
    tuner wrote — and go into a study file by `tuned =`."""
    spec = tune.load(_write(tmp_path))
    out = tmp_path / "out"
    history = tune.run(spec, out, jobs=1, progress=False)
    summary = json.loads((out / "tune.json").read_text())
    chosen = summary["chosen"]
    assert chosen["feasible"] and chosen["values"][0] < summary["default"][0]
    assert len(history) == 12 and history.loc[history["trial"] == chosen["trial"], "feasible"].item()
    for name in ("history.csv", "history.png", "pareto.png", "report.md", "report.html", "verification.toml"):
        assert (out / name).is_file(), name
    assert ("4 samples (sobol, seed 1) of friction.mu_static ~ uniform(low=0.7, high=0.9), wob_kN ~ "
            "uniform(low=40, high=70)") in (out / "report.md").read_text()
    feasible = int(history["feasible"].sum())  # the report says how many of them its best-trials table shows
    assert f"The {min(10, feasible)} best of the {feasible} meeting every constraint" in (out / "report.md").read_text()
    samples = [json.loads(p.read_text())["grid"] for p in (out / "cases").glob("*/metrics.json")]
    conditions = sorted({(g["friction.mu_static"], g["wob_kN"]) for g in samples})
    assert len(conditions) == 4  # the four samples, the same for every trial
    for mu, wob in conditions:
        proc = subprocess.run([sys.executable, "-m", "workbench", "stability", "--plant", "two-dof", "--scenario",
                               "phase1-stick-slip", "--controller", "soft-speed", "--set-file", str(out / "tuned.toml"),
                               "--json", "--set", f"friction.mu_static={mu!r}", "--set", f"wob_kN={wob!r}"],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        report = json.loads(proc.stdout)
        assert report["stable"] and report["controller"]["k"] == pytest.approx(chosen["params"]["k"], rel=1e-12)
        assert (report["gain_margin"] is None or report["gain_margin"] >= 2.0) and report["phase_margin"] >= 30.0
    uses = _write(tmp_path, f"""name = "uses"\nduration = 40.0\nwindow = 20.0\nscenarios = ["phase1-stick-slip"]
[[plants]]\nname = "two-dof"\n[[controllers]]\nname = "soft-speed"\ntuned = "{out / 'tuned.toml'}"\n""", "uses.toml")
    entry = study.load(uses).controllers[0]
    assert dict(entry.settings) == pytest.approx(chosen["params"], rel=1e-15)


@pytest.mark.timeout(60)
def test_a_report_with_no_feasible_trial_says_so_in_both_formats(tmp_path):
    """No trial meets the margins: both report.md and report.html say the tuned settings are the least violation's
    (the HTML left it out once), and the best-trials section says none is ranked instead of an empty table."""
    from workbench.tune.outputs import history_frame
    from workbench.tune.report import write_report

    spec = tune.load(_write(tmp_path))
    def trial(number, violation):
        details = {"cases": 4, **{spec.objective.label(n): v for n, v in zip(spec.objective.names, (1.2, 0.5))},
                   "gain_margin (least)": 2.0 / (1 + violation), "phase_margin_deg (least)": 35.0}
        return {"trial": number, "params": {"k": 4.0, "f_t": 0.3},
                "evaluation": Evaluation((1.2, 0.5), {"gain_margin": violation, "phase_margin_deg": -0.1}, details)}
    history = [trial(0, 0.4), trial(1, 0.1), {"trial": 2, "params": {"k": 9.0, "f_t": 0.9},
                                                "evaluation": Evaluation(None, error="the bit never slipped")}]
    chosen = best_trial(history)
    assert chosen["trial"] == 1  # the least violation
    frame = history_frame(history, spec)
    write_report(tmp_path, spec, frame, history[0]["evaluation"], chosen, {}, [], "workbench tune t.toml",
                 {"a warning of a case": 3}, 8)
    md, page = (tmp_path / "report.md").read_text(), (tmp_path / "report.html").read_text()
    for text in (md, page):
        assert "3 of the 8 design cases: a warning of a case" in text
        assert "3 trials, 0 meeting every constraint, 1 failed (first: the bit never slipped)." in text
        assert "No trial met every constraint" in text and "those of the least total violation" in text
        assert "No trial met every constraint, so none is ranked here" in text
    assert "| trial |" not in md and 'data-table="best"' not in page
    assert "tuned (trial 1)" in md and "tuned (trial 1)" in page


@pytest.mark.timeout(60)
def test_the_figures_of_a_run_where_nothing_completed_are_drawn_without_a_warning(tmp_path):
    """Every trial and the default tuning failed (a fixed setting no design case takes): the history and trade-off
    figures are still written, with no matplotlib warning (an empty legend printed one to the user)."""
    import warnings

    from workbench.tune.outputs import history_figure, pareto_figure

    spec = tune.load(_write(tmp_path))
    assert len(spec.objective.names) == 2  # (the trade-off figure is drawn for a weighed objective)
    failed = Evaluation(None, error="controller.dt = 0.0001: expected a positive whole multiple of dt = 0.001 s")
    history = [{"trial": i, "params": {"k": 4.0, "f_t": 0.3}, "evaluation": failed} for i in range(3)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        paths = (history_figure(history, spec, failed, tmp_path / "history.png"),
                 pareto_figure(history, spec, failed, None, tmp_path / "pareto.png"))
    assert all(p.stat().st_size > 0 for p in paths)


@pytest.mark.timeout(300)
def test_processes_and_dask_give_the_serial_history(tmp_path):
    """The batches' cases on two processes and on a Dask cluster: the same trials, the same history."""
    from distributed import LocalCluster

    spec = tune.with_trials(tune.load(_write(tmp_path)), 6)
    serial = tune.run(spec, tmp_path / "serial", jobs=1, progress=False, verify=False)
    jobs = tune.run(spec, tmp_path / "jobs", jobs=2, progress=False, verify=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = tune.run(spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False, verify=False)
    pd.testing.assert_frame_equal(jobs, serial)
    pd.testing.assert_frame_equal(dask, serial)
    assert len(serial) == 6 and serial["error"].eq("").all()


KILLED = TUNING.replace("trials = 12", "trials = 20").replace("samples = 4", "samples = 8").replace(
    "duration = 40.0", "duration = 60.0").replace("weigh = [\"tracking_rms_relative\"]", "")


def _controller_table(path: Path) -> str:
    return "\n".join(line for line in path.read_text().splitlines() if not line.startswith("#"))


@pytest.mark.timeout(600)
def test_a_killed_tuning_run_continues_to_the_result_of_an_uninterrupted_one(tmp_path):
    """SIGKILL once a few batches are on disk, rerun into the same directory: the history and the tuned settings
    equal those of an uninterrupted run, and the rerun computed only the cases the killed run had not."""
    path = _write(tmp_path, KILLED)
    command = [sys.executable, "-m", "workbench", "tune", str(path), "--jobs", "1", "--no-verify", "--out"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    killed = tmp_path / "killed"
    proc = subprocess.Popen([*command, str(killed)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            history = killed / "history.csv"
            if history.is_file() and len(pd.read_csv(history)) >= 6:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed mid-way"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    done_before = len(pd.read_csv(killed / "history.csv"))
    assert 6 <= done_before < 20 and not (killed / "tuned.toml").exists()
    for out in (killed, tmp_path / "whole"):
        finished = subprocess.run([*command, str(out)], capture_output=True, text=True, timeout=400, env=env)
        assert finished.returncode == 0, finished.stderr[-2000:]
    whole = tmp_path / "whole"
    pd.testing.assert_frame_equal(pd.read_csv(killed / "history.csv"), pd.read_csv(whole / "history.csv"))
    assert _controller_table(killed / "tuned.toml") == _controller_table(whole / "tuned.toml")
    rerun, uninterrupted = (json.loads((d / "tune.json").read_text())["cases_run"] for d in (killed, whole))
    assert uninterrupted == 8 * (20 + 1) and rerun <= uninterrupted - 8 * done_before


BAD = [
    ('k = { low = 1.0, high = 12.0, log = true }', 'kk = { low = 1.0, high = 12.0 }', "search.kk: not a setting of 'soft-speed'"),
    ('k = { low = 1.0, high = 12.0, log = true }', 'k = { low = 12.0, high = 1.0 }', "search.k: low = 12.0 is not below high = 1.0"),
    ('measure = "cvar"', 'measure = "median"', "objective.measure = 'median': unknown"),
    ('alpha = 0.5', 'alpha = 1.5', "objective.alpha = 1.5: expected a tail fraction in (0, 1]"),
    ('gain_margin = 2.0', 'gain_margn = 2.0', "constraints.gain_margn"),
    ('controller = "soft-speed"', 'controller = "open-loop"', "controller = 'open-loop': expected one of"),
    ('seed = 0', 'seed = 0\nmethod = "cmaes"', "optimiser.method = 'cmaes' searches one objective"),
    ('trials = 12', 'trials = 0', "optimiser.trials = 0: expected an integer >= 1"),
    ('window = 20.0', 'window = 20.0\nset = { dt = 0.0001 }',
     "controller 'soft-speed': controller.dt = 0.0001 s is not a whole multiple of the simulation step dt = 0.001 s"),
    # a searched sample period: a continuous range, or a grid not on the plant's steps, would fail trials' cases
    ('f_t = { low = 0.05, high = 1.0, log = true }', 'f_t = { low = 0.05, high = 1.0, log = true }\n'
     'dt = { low = 0.005, high = 0.05 }', "search.dt: a sample period drawn from a continuous range"),
    ('f_t = { low = 0.05, high = 1.0, log = true }', 'f_t = { low = 0.05, high = 1.0, log = true }\n'
     'dt = { low = 0.005, high = 0.05, step = 0.0025 }',
     "search.dt: step = 0.0025 s is not a whole multiple of the simulation step dt = 0.001 s of plant 'two-dof'"),
    ('f_t = { low = 0.05, high = 1.0, log = true }', 'f_t = { low = 0.05, high = 1.0, log = true }\n'
     'dt = { low = 0.0055, high = 0.05, step = 0.005 }', "search.dt: low = 0.0055 s is not a whole multiple"),
    ('wob_kN = { distribution = "uniform", low = 40, high = 70 }',
     'wob = { distribution = "uniform", low = 4e4, high = 7e4 }\n[grid]\nwob_kN = [50]',
     "uncertainty.parameters.wob: sets the scenario's wob, as grid.wob_kN does"),
    ('[constraints]', '[verification]\ngrid = { wob_kN = [40, 60], wob = [5e4] }\n[constraints]',
     "verification.grid.wob: sets the scenario's wob, as verification.grid.wob_kN does"),
]


def test_a_sample_period_searched_on_the_plants_steps_is_accepted(tmp_path):
    """A grid of sample periods whose low and step are whole numbers of the plant's 1 ms step loads: each value
    it can draw is one (the refusals are in BAD)."""
    text = TUNING.replace('f_t = { low = 0.05, high = 1.0, log = true }',
                          'f_t = { low = 0.05, high = 1.0, log = true }\ndt = { low = 0.005, high = 0.05, step = 0.005 }')
    spec = tune.load(_write(tmp_path, text))
    assert [(r.key, r.low, r.step) for r in spec.search][-1] == ("dt", 0.005, 0.005)


def test_a_map_axis_replaces_the_uncertain_key_that_sets_the_same_value(tmp_path):
    """The verification map over wob (N) leaves out the uncertain wob_kN, as it leaves out a key of its own name:
    the verification study then samples only the friction at each of the map's WOBs."""
    from workbench.tune.outputs import verification_toml

    spec = tune.load(_write(tmp_path, TUNING.replace("[constraints]", "[verification]\ngrid = { wob = [4e4, 6e4] }\n"
                                                     "[constraints]")))
    path = tmp_path / "verification.toml"
    path.write_text(verification_toml(spec, {"k": 3.0, "f_t": 0.3}))
    verification = study.load(path)
    assert verification.uncertainty.keys == ("friction.mu_static",) and verification.grid == (("wob", (4e4, 6e4)),)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("old, new, message", BAD)
def test_bad_tuning_files_are_refused_in_one_line(tmp_path, old, new, message):
    assert old in TUNING
    path = _write(tmp_path, TUNING.replace(old, new))
    proc = subprocess.run([sys.executable, "-m", "workbench", "tune", str(path), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert message in lines[0], lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.timeout(120)
def test_a_settings_file_for_another_controller_is_refused_in_one_line(tmp_path):
    settings = tmp_path / "tuned.toml"
    settings.write_text('[controller]\nname = "soft-speed"\nk = 3.0\n')
    proc = subprocess.run([sys.executable, "-m", "workbench", "stability", "--plant", "two-dof", "--scenario",
                           "phase1-stick-slip", "--controller", "pi", "--set-file", str(settings)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "holds settings of 'soft-speed', but --controller is 'pi'" in proc.stderr
