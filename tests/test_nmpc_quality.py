"""``studies/nmpc_quality.py`` (issue 14, item 2): the ensembles it judges chaotic cases by perturb nothing
but the weight on bit, by a millionth at most, and its screening and comparison apply the issue's bounds."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from workbench import study
from workbench.sim.scenarios import get_scenario

_SPEC = importlib.util.spec_from_file_location(
    "nmpc_quality", Path(__file__).resolve().parents[1] / "studies" / "nmpc_quality.py")
quality = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(quality)

pytestmark = pytest.mark.timeout(60)


def _plan(tmp_path, scheme, scenario, samples):
    path = tmp_path / f"{scheme}-{samples}.toml"
    path.write_text(quality.study_text(scheme, scenario, samples))
    return study.plan(study.load(path))


def test_the_ensembles_perturb_only_the_weight_on_bit_by_a_millionth(tmp_path):
    nominal = get_scenario("phase2-stick-slip").config()
    cases = _plan(tmp_path, "converged", "phase2-stick-slip", 8)
    assert len(cases) == 3 * 2 * 8  # the fidelity study's plants x its NMPC controllers x the samples
    wobs = set()
    for case in cases:
        scenario = dict(case.config["scenario"])
        wob = scenario.pop("wob")
        assert scenario == {k: v for k, v in nominal.items() if k != "wob"}
        assert 0.0 < abs(wob / nominal["wob"] - 1.0) <= quality.PERTURBATION
        assert case.config["controller"]["settings"] == {"scheme": "converged"}
        wobs.add(wob)
    assert len(wobs) == 8
    # the screening's runs are the first half of a 16-run ensemble, and those the first half of a 32-run one
    # (--ensemble 32): the script reuses them
    sixteen = {c.id for c in _plan(tmp_path, "converged", "phase2-stick-slip", 16)}
    assert {c.id for c in cases} <= sixteen
    assert sixteen <= {c.id for c in _plan(tmp_path, "converged", "phase2-stick-slip", 32)}


def _refusal(tmp_path, *options) -> str:
    """The script run with ``options``: it exits 2 without a traceback and before writing anything; the last
    line of what it says."""
    script = Path(__file__).resolve().parents[1] / "studies" / "nmpc_quality.py"
    done = subprocess.run([sys.executable, str(script), "--out", str(tmp_path / "out"), *options],
                          capture_output=True, text=True, timeout=50)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()  # refused before anything is written
    return done.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("size", ["24", "8", "0"])
def test_an_ensemble_size_the_sobol_design_cannot_extend_is_refused_with_exit_2(tmp_path, size):
    last = _refusal(tmp_path, "--ensemble", size)
    assert f"--ensemble {size}: expected a power of 2 of at least 16" in last


def test_the_spread_is_a_fraction_of_each_bound():
    runs = [{"ssi": 1.0, "stick_fraction": 0.10, "tracking_rms": 2.0},
            {"ssi": 1.01, "stick_fraction": 0.105, "tracking_rms": 2.2}]
    assert quality.spread(runs) == pytest.approx({"ssi": 0.5, "stick_fraction": 0.5, "tracking_rms": 1.0})
    quiet = [{"ssi": 0.0, "stick_fraction": 0.0, "tracking_rms": t} for t in (1e-6, 5e-5)]
    assert quality.spread(quiet)["tracking_rms"] == 0.0  # both below the floor: solver noise


def test_ensembles_are_judged_by_the_confidence_interval_of_their_means():
    tight = np.array([1.0, 1.001, 0.999, 1.0005, 0.9995])
    # a difference of 0.005 known to within about 0.001: shown within 0.02, shown outside 0.002
    assert quality.judge(tight, tight + 0.005, 0.02)[0] == "shown"
    assert quality.judge(tight, tight + 0.005, 0.002)[0] == "outside"
    # the same means, spread a hundred times wider: five runs cannot tell
    wide = 1.0 + 100.0 * (tight - 1.0)
    answer, (low, high) = quality.judge(wide, wide + 0.005, 0.02)
    assert answer == "not resolved, mean inside" and low < -0.02 and high > 0.02
    # the Welch interval of two samples of equal size and spread: ± t(0.975, dof) · s · sqrt(2 / n)
    half = stats.t.ppf(0.975, 8) * np.std(wide, ddof=1) * np.sqrt(2 / 5)
    assert (low, high) == pytest.approx((0.005 - half, 0.005 + half), rel=1e-12)
    # no spread in either (a stick fraction of 0 throughout): the difference itself
    assert quality.judge(np.zeros(4), np.zeros(4), 0.01) == ("shown", (0.0, 0.0))


def test_ensembles_of_the_same_draws_are_judged_by_their_draw_by_draw_differences():
    """Two schemes on the same WOB draws: what the draw does to both cancels in their differences, so a
    spread over the draws a hundred times the difference's noise does not hide that they agree."""
    wide = 1.0 + 0.1 * np.array([0.0, 1.0, -1.0, 0.5, -0.5])
    noise = 1e-4 * np.array([1.0, -1.0, 2.0, -2.0, 0.0])
    answer, (low, high) = quality.judge(wide, wide + 0.005 + noise, 0.02, paired=True)
    # the interval of the mean of five differences: 0.005 ± t(0.975, 4) · s_d / sqrt(5)
    half = stats.t.ppf(0.975, 4) * np.std(noise, ddof=1) / np.sqrt(5)
    assert answer == "shown" and (low, high) == pytest.approx((0.005 - half, 0.005 + half), rel=1e-9)
    # unpaired, the same numbers are the spread of the draws: not resolved
    assert quality.judge(wide, wide + 0.005 + noise, 0.02)[0] == "not resolved, mean inside"
    # a difference with no spread at all is exact
    assert quality.judge(wide, wide + 0.005, 0.002, paired=True) == ("outside", pytest.approx((0.005, 0.005)))


def test_ensembles_are_paired_only_on_the_same_draws_in_the_same_order():
    def runs(*wobs):
        return [{"grid.wob_kN": w} for w in wobs]

    assert quality.same_draws(runs(100.0, 100.00001), runs(100.0, 100.00001))
    assert not quality.same_draws(runs(100.0, 100.00001), runs(100.00001, 100.0))
    assert not quality.same_draws(runs(100.0, 100.00001), runs(100.0, 100.00002))
    assert not quality.same_draws(runs(100.0), runs(100.0))  # one run: no interval to pair
    assert not quality.same_draws([{}, {}], [{}, {}])  # draws not known


def test_a_case_is_within_the_bounds_only_if_every_metric_is_shown_within():
    def ensemble(ssi, stick, tracking, scale):
        return [{"ssi": ssi + d, "stick_fraction": stick + d / 10, "tracking_rms": tracking * (1 + d)}
                for d in scale * np.array([-1.0, -0.5, 0.0, 0.5, 1.0])]

    key = ("two-dof", "multi-dof", "phase2-stick-slip")
    near = quality.ensemble_table({key: ensemble(1.08, 0.12, 5.0, 1e-3)}, {key: ensemble(1.085, 0.122, 5.1, 1e-3)})
    assert "1 within the bounds, 0 not resolved, 0 outside" in near
    wide = quality.ensemble_table({key: ensemble(1.08, 0.12, 5.0, 0.05)}, {key: ensemble(1.085, 0.122, 5.1, 0.05)})
    assert "0 within the bounds, 1 not resolved, 0 outside" in wide
    far = quality.ensemble_table({key: ensemble(1.08, 0.12, 5.0, 1e-3)}, {key: ensemble(1.08, 0.15, 5.0, 1e-3)})
    assert "0 within the bounds, 0 not resolved, 1 outside" in far and "1 of 1 with the same verdict" in far


@pytest.mark.parametrize("argument, setting, value", [("globalization", "rti_globalization", "trust-region"),
                                                     ("rti_start", "rti_start", "held")])
def test_the_iterations_globalisation_and_start_reach_its_cases_and_keep_them_apart(tmp_path, argument, setting,
                                                                                   value):
    """``--globalization trust-region`` and ``--rti-start held`` set the iteration's cases' ``rti_globalization``
    and ``rti_start`` (and only theirs), so their ids differ from the default's: the two sets of runs cannot be
    taken for each other."""
    plain = quality.study_text("rti", "phase2-stick-slip", 8)
    other = quality.study_text("rti", "phase2-stick-slip", 8, **{argument: value})
    (tmp_path / "plain.toml").write_text(plain)
    (tmp_path / "other.toml").write_text(other)
    cases = {name: study.plan(study.load(tmp_path / f"{name}.toml")) for name in ("plain", "other")}
    assert {c.config["controller"]["settings"][setting] for c in cases["other"]} == {value}
    assert all(setting not in c.config["controller"]["settings"] for c in cases["plain"])
    assert not {c.id for c in cases["plain"]} & {c.id for c in cases["other"]}


def test_an_iteration_start_without_a_case_is_refused_with_exit_2(tmp_path):
    assert "--rti-start held: expected with --case" in _refusal(tmp_path, "--rti-start", "held")


def test_a_case_is_named_by_design_plant_and_scenario_of_the_study():
    known = quality._known_cases()
    assert len(known) == 2 * 3 * 4  # the NMPC controllers' designs x the plants x the scenarios
    keys = quality.case_keys(["two-dof/rom16/phase2-stick-slip", "two-dof/multi-dof/phase2-stick-slip",
                              "two-dof/rom16/phase2-stick-slip"], known)
    assert keys == [("two-dof", "rom16", "phase2-stick-slip"), ("two-dof", "multi-dof", "phase2-stick-slip")]
    for bad in ("two-dof/rom16", "two-dof/rom16/phase3", "rom32/rom16/phase2-stick-slip"):
        with pytest.raises(ValueError, match=f"--case '{bad}': expected a case of the study"):
            quality.case_keys([bad], known)


def test_an_unknown_case_is_refused_with_exit_2_before_anything_is_written(tmp_path):
    last = _refusal(tmp_path, "--case", "two-dof/rom16/phase3")
    assert "--case 'two-dof/rom16/phase3'" in last and "SCENARIO one of phase1-smooth" in last


@pytest.mark.parametrize("options", [["--mu-init", "0.1"],
                                     ["--mu-init", "0", "--case", "two-dof/rom16/phase2-stick-slip"],
                                     ["--mu-init", "0.001", "--case", "two-dof/rom16/phase2-stick-slip"]])
def test_a_barrier_start_without_a_case_or_not_another_than_the_references_is_refused_with_exit_2(tmp_path, options):
    last = _refusal(tmp_path, *options)
    assert f"--mu-init {float(options[1]):g}: expected with --case a value > 0 other than the reference's 0.001" in last


@pytest.mark.parametrize("stage", ["single", "screening"])
@pytest.mark.parametrize("options", [("--case", "two-dof/rom16/phase2-stick-slip"), ("--ensemble", "32")])
def test_stopping_before_the_ensembles_refuses_an_ensemble_option_with_exit_2(tmp_path, stage, options):
    last = _refusal(tmp_path, "--stop-after", stage, *options)
    assert f"--stop-after {stage}: expected without --case and --ensemble" in last
