"""Uncertainty in studies (workbench/study/uncertainty.py): the sampler, the Wilson interval, and the
probability of stick–slip against a boundary located independently by bisection of direct simulations."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import plants
from controllers import build_controller
from plants.validation import ConfigError
from workbench import study
from workbench.analysis.metrics import all_metrics
from workbench.sim.loop import simulate
from workbench.sim.scenarios import apply_scenario_overrides, get_scenario
from workbench.study.uncertainty import draw, parse_uncertainty, stick_slip_probability, wilson_interval

PARAMETERS = {
    "friction.mu_static": {"distribution": "uniform", "low": 0.7, "high": 0.9},
    "wob_kN": {"distribution": "truncnormal", "mean": 100.0, "std": 15.0, "low": 70.0, "high": 130.0},
    "bit.inertia": {"distribution": "lognormal", "median": 300.0, "sigma": 0.2},
    "friction.stribeck_decay": {"distribution": "normal", "mean": 0.9, "std": 0.05},
}


def _uncertainty(seed=3, samples=64, design="sobol", parameters=None):
    return parse_uncertainty("study.toml", {"samples": samples, "seed": seed, "design": design,
                                            "parameters": parameters or PARAMETERS})


@pytest.mark.parametrize("design", ["sobol", "lhs"])
def test_the_same_seed_gives_the_same_samples_and_another_seed_others(design):
    a, b, c = (draw(_uncertainty(seed, design=design)) for seed in (3, 3, 4))
    assert a == b
    assert all(x != y for x, y in zip(a, c))
    assert [k for k, _ in a[0]] == list(PARAMETERS)


@pytest.mark.parametrize("design", ["sobol", "lhs"])
def test_each_marginal_is_stratified_and_maps_through_its_distribution(design):
    """Both designs put exactly one of n points in each of n equal strata of every coordinate (Latin hypercube
    by construction; a scrambled Sobol set of 2^m points as a (t, m, s)-net); through the inverse CDF the
    strata are the distribution's n-quantiles."""
    u = _uncertainty(design=design)
    samples = draw(u)
    n = len(samples)
    for j, p in enumerate(u.parameters):
        values = np.array([s[j][1] for s in samples])
        strata = np.floor(p.frozen().cdf(values) * n).astype(int)
        assert sorted(strata) == list(range(n)), p.key
    columns = {k: np.array([dict(s)[k] for s in samples]) for k in PARAMETERS}
    assert np.all((columns["wob_kN"] >= 70.0) & (columns["wob_kN"] <= 130.0))
    assert np.all((columns["friction.mu_static"] >= 0.7) & (columns["friction.mu_static"] <= 0.9))
    assert np.median(columns["bit.inertia"]) == pytest.approx(300.0, rel=0.02)  # 64 strata: within a stratum


def test_wilson_interval_against_its_definition():
    """Its end points are the two roots p of (p̂ − p)² = z²·p·(1 − p)/n (z = 1.95996 at 95 %), and for
    0 or n successes the closed forms z²/(n + z²) and n/(n + z²)."""
    z = 1.959963984540054
    for k, n in ((0, 10), (3, 10), (5, 8), (8, 8), (17, 40)):
        low, high = wilson_interval(k, n)
        for p in (low, high):
            if 0.0 < p < 1.0:
                assert (k / n - p) ** 2 == pytest.approx(z * z * p * (1 - p) / n, rel=1e-9)
    assert wilson_interval(0, 10) == (0.0, pytest.approx(z * z / (10 + z * z), rel=1e-12))
    assert wilson_interval(8, 8) == (pytest.approx(8 / (8 + z * z), rel=1e-12), 1.0)
    summary = stick_slip_probability([0.1, 0.2, math.inf, math.nan, 0.05], 0.15)
    assert (summary["samples"], summary["missing"], summary["stick_slip"]) == (5, 1, 2)
    assert summary["probability"] == 0.5


@pytest.mark.parametrize("table, words", [
    ({"samples": 8, "parameters": {"x": {"distribution": "beta", "a": 1}}}, ["uncertainty.parameters.x.distribution", "beta"]),
    ({"samples": 8, "parameters": {"x": {"distribution": "uniform", "low": 2, "high": 1}}}, ["uncertainty.parameters.x", "low = 2"]),
    ({"samples": 8, "parameters": {"x": {"distribution": "normal", "mean": 1}}}, ["uncertainty.parameters.x", "std"]),
    ({"samples": 8, "parameters": {"x": {"distribution": "lognormal", "median": -1, "sigma": 0.1}}}, ["median", "> 0"]),
    ({"samples": 12, "parameters": {"x": {"distribution": "uniform", "low": 0, "high": 1}}}, ["samples = 12", "power of 2"]),
    ({"samples": 1, "parameters": {"x": {"distribution": "uniform", "low": 0, "high": 1}}}, ["samples = 1", ">= 2"]),
    ({"samples": 8, "design": "halton", "parameters": {"x": {"distribution": "uniform", "low": 0, "high": 1}}}, ["design", "halton"]),
    ({"samples": 8, "parameters": {"sample": {"distribution": "uniform", "low": 0, "high": 1}}}, ["sample", "reserved"]),
    ({"samples": 8, "parameters": {}}, ["uncertainty.parameters", "non-empty"]),
])
def test_bad_uncertainty_tables_name_the_key(table, words):
    with pytest.raises(ConfigError) as error:
        parse_uncertainty("s.toml", table)
    for word in words:
        assert word in str(error.value), (word, str(error.value))


STUDY = """
name = "wob-uncertain"
duration = 100.0
window = 40.0
scenarios = ["phase2-stick-slip"]
[[plants]]
name = "two-dof"
[[controllers]]
name = "open-loop"
[grid]
omega_rpm = [120]
[uncertainty]
samples = 32
seed = 11
design = "lhs"
[uncertainty.parameters]
wob_kN = { distribution = "uniform", low = 40.0, high = 120.0 }
"""


def _ssi(wob_kN: float) -> float:
    scenario = apply_scenario_overrides(get_scenario("phase2-stick-slip"), {"omega_rpm": 120, "wob_kN": wob_kN})
    plant = plants.build_plant("two-dof", scenario.phase)
    result = simulate(plant, scenario, build_controller("open-loop", plant, scenario), duration=100.0)
    return all_metrics(result, 40.0)["ssi"]


@pytest.mark.timeout(240)
def test_probability_of_stick_slip_over_an_uncertain_wob_across_a_located_boundary(tmp_path):
    """The open loop on the 2-DOF at 120 rpm smooths below about 75 kN and stick–slips above (a sweep: ssi
    ≤ 0.013 at 20–70 kN, ≥ 1.08 at 80–140 kN). Bisection of direct simulations locates the boundary w* to
    0.04 kN (measured 75.6 kN); with WOB uniform on [40, 120] kN the probability is (120 − w*)/80 (0.555).
    A Latin hypercube of 32 puts one sample in each 2.5 kN stratum, so the study's fraction is within 1/32 of
    it (measured 17/32 = 0.531), and its Wilson interval holds it ([0.36, 0.69])."""
    lo, hi = 70.0, 80.0
    assert _ssi(lo) < 0.15 <= _ssi(hi)
    for _ in range(8):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _ssi(mid) < 0.15 else (lo, mid)
    truth = (120.0 - 0.5 * (lo + hi)) / 80.0
    path = tmp_path / "wob.toml"
    path.write_text(STUDY)
    study.run(study.load(path), tmp_path / "out", jobs=1, progress=False)
    cases = pd.read_csv(tmp_path / "out" / "cases.csv")
    assert len(cases) == 32 and (cases.status == "ok").all()
    fraction = float(np.mean(cases.ssi >= 0.15))
    assert abs(fraction - truth) <= 1.0 / 32 + 1e-9
    k = int(np.sum(cases.ssi >= 0.15))
    low, high = wilson_interval(k, 32)
    assert low <= truth <= high
    report = (tmp_path / "out" / "report.md").read_text()
    rows = [line for line in report.splitlines() if line.startswith("| two-dof | open-loop | phase2-stick-slip | 120 |")]
    assert f"| 32 / 32 | {k} | {k / 32:.2f} [{low:.2f}, {high:.2f}] |" in rows[0]
    # the bands: percentiles as sample values, p5 / p50 / p95 of 32 = the 2nd, 16th and 31st smallest
    ordered = np.sort(cases.ssi.to_numpy())
    assert f"| {ordered[1]:.3f} / {ordered[15]:.3f} / {ordered[30]:.3f} |" in rows[1]
    ordered = np.sort(cases.stick_fraction.to_numpy())
    assert f"| {ordered[1]:.3f} / {ordered[15]:.3f} / {ordered[30]:.3f} |" in rows[1]


def test_a_sampled_key_that_no_plant_has_is_refused_naming_the_table(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(STUDY.replace("wob_kN = {", '"bit.mystery" = {'))
    with pytest.raises(ConfigError, match=r"uncertainty\.parameters\.bit\.mystery: not a scenario key"):
        study.plan(study.load(path))
    path.write_text(STUDY.replace("omega_rpm = [120]", "omega_rpm = [120]\nwob_kN = [60]"))
    with pytest.raises(ConfigError, match=r"uncertainty\.parameters\.wob_kN: also grid\.wob_kN"):
        study.load(path)


@pytest.mark.parametrize("grid, uncertain, message", [
    ("wob = [60e3]", None, r"uncertainty\.parameters\.wob_kN: sets the scenario's wob, as grid\.wob does"),
    ("omega_d = [12.0]", None, r"grid\.omega_d: sets the scenario's omega_d, as grid\.omega_rpm does"),
    (None, 'wob = { distribution = "uniform", low = 4e4, high = 1.2e5 }',
     r"uncertainty\.parameters\.wob: sets the scenario's wob, as uncertainty\.parameters\.wob_kN does"),
])
def test_two_axes_that_set_one_scenario_value_are_refused_naming_both(tmp_path, grid, uncertain, message):
    """A grid's wob and an uncertain wob_kN both set the weight on bit: one would silently override the other."""
    text = STUDY.replace("omega_rpm = [120]", f"omega_rpm = [120]\n{grid}") if grid else STUDY
    path = tmp_path / "two.toml"
    path.write_text(text + (uncertain + "\n" if uncertain else ""))
    with pytest.raises(ConfigError, match=message):
        study.load(path)


def test_the_command_line_refuses_a_bad_uncertainty_table_in_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(STUDY.replace('distribution = "uniform"', 'distribution = "weibull"'))
    proc = subprocess.run([sys.executable, "-m", "workbench", "study", "run", str(path), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "uncertainty.parameters.wob_kN.distribution = 'weibull'" in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_a_wob_speed_grid_under_uncertain_friction_maps_the_probability(tmp_path):
    """Samples of another key at every grid point: the map is the probability of stick–slip per grid point
    (the fraction of its samples at or above the threshold): the figure is drawn, and the report's table
    gives each grid point's count, checked against cases.csv."""
    path = tmp_path / "map.toml"
    path.write_text(STUDY.replace("omega_rpm = [120]", "omega_rpm = [60, 120]\nwob_kN = [60.0, 100.0]")
                    .replace("samples = 32", "samples = 4").replace('design = "lhs"', 'design = "sobol"')
                    .replace('wob_kN = { distribution = "uniform", low = 40.0, high = 120.0 }',
                             '"friction.mu_static" = { distribution = "uniform", low = 0.6, high = 0.9 }')
                    .replace("duration = 100.0", "duration = 20.0").replace("window = 40.0", "window = 10.0"))
    study.run(study.load(path), tmp_path / "out", jobs=1, progress=False)
    out = tmp_path / "out"
    assert (out / "figures" / "map_open-loop_phase2-stick-slip.png").is_file()
    cases = pd.read_csv(out / "cases.csv")
    assert len(cases) == 16 and cases.groupby(["grid.omega_rpm", "grid.wob_kN"]).size().eq(4).all()
    report = (out / "report.md").read_text()
    for (rpm, wob), group in cases.groupby(["grid.omega_rpm", "grid.wob_kN"]):
        k = int((group.ssi >= 0.15).sum())
        row = next(line for line in report.splitlines()
                   if line.startswith(f"| two-dof | open-loop | phase2-stick-slip | {rpm:g} | {wob:g} |"))
        assert f"| 4 / 4 | {k} | {k / 4:.2f} [" in row


def test_a_grid_of_words_under_uncertainty_keeps_its_points_apart(tmp_path):
    """Grid values need not be numbers (a top-drive kind): each stays a point of its own in the table."""
    path = tmp_path / "kinds.toml"
    path.write_text(STUDY.replace("omega_rpm = [120]", '"top_drive.kind" = ["speed", "dc-motor"]')
                    .replace("samples = 32", "samples = 4").replace("duration = 100.0", "duration = 10.0")
                    .replace("window = 40.0", "window = 5.0"))
    study.run(study.load(path), tmp_path / "out", jobs=1, progress=False)
    report = (tmp_path / "out" / "report.md").read_text()
    for kind in ("speed", "dc-motor"):
        assert any(line.startswith(f"| two-dof | open-loop | phase2-stick-slip | {kind} | 4 / 4 |")
                   for line in report.splitlines()), kind
