"""The whole-rig metrics and verdict (issue 17): each metric on synthetic signals whose value is known in
closed form, and each criterion tripped alone by a signal that breaks only what it judges."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plants.validation import ConfigError
from workbench.analysis import metrics
from workbench.analysis.verdict import CRITERIA, PASS, Thresholds, failures, verdict
from workbench.sim.result import SimResult

OMEGA_D = 20.0  # rad/s
TORQUE = 9e3  # N·m
DURATION, WINDOW, DT = 100.0, 40.0, 0.01  # s
T = np.arange(0.0, DURATION + DT / 2, DT)
#: 0.5 Hz: 20 whole periods in the window, sampled at the peaks (1/DT = 200 samples per period).
WAVE = np.sin(2 * np.pi * 0.5 * T)
CONTROLLER_DT = 0.05  # s


def _result(omega_bit=None, omega_td=None, torque=None, limits=None, log=None) -> SimResult:
    """A run that passes every criterion, with any signal replaced."""
    signals = {
        "omega_bit": np.full_like(T, OMEGA_D) if omega_bit is None else omega_bit,
        "omega_td": np.full_like(T, OMEGA_D) if omega_td is None else omega_td,
        "torque_surface": np.full_like(T, TORQUE) if torque is None else torque,
        "torque_td": np.full_like(T, TORQUE),
        "stuck": np.zeros_like(T),
    }
    ticks = np.arange(0.0, DURATION, DT)
    drive = {"t": ticks, "rate_limited": np.zeros_like(ticks), "torque_limited": np.zeros_like(ticks),
             "voltage_limited": np.zeros_like(ticks)}
    drive.update(limits or {})
    samples = np.arange(0.0, DURATION, CONTROLLER_DT)
    solver = {"t": samples, "solve_time": np.full_like(samples, 1e-3), "success": np.ones_like(samples),
              "source": ["nmpc"] * len(samples)}
    solver.update(log or {})
    return SimResult(T, signals, np.zeros((0, 2)), omega_d=OMEGA_D, log=solver, drive_limits=drive)


def _in_window(times: np.ndarray, fraction: float) -> np.ndarray:
    """1 on the first ``fraction`` of the window's samples (and on every sample before the window, which
    must not count), else 0."""
    start = DURATION - WINDOW
    flags = (times < start).astype(float)
    flags[(times >= start) & (times < start + fraction * WINDOW)] = 1.0
    return flags


def test_new_metrics_equal_their_closed_forms():
    td = OMEGA_D * (1.0 + 0.25 * WAVE)
    torque = TORQUE * (1.0 + 0.4 * WAVE)
    bit = OMEGA_D * (1.0 + 0.1 * WAVE)
    ticks = np.arange(0.0, DURATION, DT)
    later = DURATION - WINDOW + 10.0  # 10 s into the window
    voltage = ((ticks >= later) & (ticks < later + 0.02 * WINDOW)).astype(float)
    limits = {"torque_limited": _in_window(ticks, 0.03), "voltage_limited": voltage,
              "rate_limited": _in_window(ticks, 0.07)}
    samples = np.arange(0.0, DURATION, CONTROLLER_DT)
    failed = _in_window(samples, 0.1)
    source = np.where(_in_window(samples, 0.04) > 0, "fallback soft-speed", "nmpc").tolist()
    result = _result(bit, td, torque, limits, {"success": 1.0 - failed, "source": source})
    m = metrics.all_metrics(result, WINDOW)
    assert m["omega_td_oscillation"] == pytest.approx(0.25, rel=1e-12)  # (max − min)/(2 mean) of ω_td
    assert m["torque_oscillation"] == pytest.approx(0.4, rel=1e-12)
    # RMS of 0.1·ω_D·sin over whole periods: 0.1/√2 of ω_D (the trapezoid-free sample mean: 4001
    # samples, the last one repeating the first phase, shifts it by about 1e-4)
    assert m["tracking_rms_relative"] == pytest.approx(0.1 / math.sqrt(2.0), rel=5e-4)
    assert m["tracking_rms_relative"] == pytest.approx(metrics.tracking_rms(result, WINDOW) / OMEGA_D, rel=1e-15)
    # torque limit 3 % of the window's ticks, the voltage limit another 2 % (disjoint), rate 7 %
    assert m["saturation_fraction"] == pytest.approx(0.05, abs=1.0 / 4000)
    assert m["rate_limit_fraction"] == pytest.approx(0.07, abs=1.0 / 4000)
    assert m["nmpc_failure_fraction"] == pytest.approx(0.10, abs=1.0 / 800)
    assert m["fallback_fraction"] == pytest.approx(0.04, abs=1.0 / 800)
    assert m["nmpc_failures"] == int(failed.sum())  # the whole run, window or not (the bit slips throughout)
    assert m["nmpc_failures_startup"] == 0


def test_failed_solves_are_counted_apart_before_and_after_the_break_away():
    """Stuck until 2 s: the failures at 0, 0.05 and 1.95 s are the start-up's, those at 2.0 s (the first record
    with the bit slipping) and 50 s steady operation's; a bit that never slips makes them all start-up."""
    samples = np.arange(0.0, DURATION, CONTROLLER_DT)
    failed = np.isin(np.round(samples, 6), [0.0, 0.05, 1.95, 2.0, 50.0]).astype(float)
    result = _result(log={"success": 1.0 - failed})
    result.signals["stuck"] = (T < 2.0 - DT / 2).astype(float)
    m = metrics.all_metrics(result, WINDOW)
    assert (m["nmpc_failures_startup"], m["nmpc_failures"]) == (3, 2)
    result.signals["stuck"] = np.ones_like(T)
    m = metrics.all_metrics(result, WINDOW)
    assert (m["nmpc_failures_startup"], m["nmpc_failures"]) == (5, 0)


def test_constant_signals_and_runs_without_drive_or_solver():
    result = _result()
    result.drive_limits = {}
    result.log = {}
    m = metrics.all_metrics(result, WINDOW)
    assert m["omega_td_oscillation"] == 0.0 and m["torque_oscillation"] == 0.0 and m["tracking_rms_relative"] == 0.0
    assert "saturation_fraction" not in m and "nmpc_failure_fraction" not in m  # not applicable: absent
    assert failures(m) == ()
    swinging = _result(omega_td=5.0 * WAVE)  # about a zero mean (up to rounding): unbounded, and failing
    assert metrics.omega_td_oscillation(swinging, WINDOW) > 1e6
    assert "top-drive oscillation" in failures(metrics.all_metrics(swinging, WINDOW))


def test_a_top_drive_at_rest_does_not_oscillate():
    """A stalled string (the NMPC with a 2-DOF model on Well B held 5.7 kN·m against the string's wellbore
    friction, ω_td decaying to 1e-13 rad/s): the ratio of round-off gave 20.1 and the verdict 'top-drive
    oscillation'. At rest below the bit's stuck speed throughout: 0; a swing about a zero mean that reaches
    the stuck speed, or a slow turn, is still measured."""
    rng = np.random.default_rng(1)
    stalled = _result(omega_bit=np.zeros_like(T), omega_td=1e-13 * rng.random(T.shape))
    assert metrics.omega_td_oscillation(stalled, WINDOW) == 0.0
    assert failures(metrics.all_metrics(stalled, WINDOW)) == ("stick-slip", "poor tracking")
    assert metrics.omega_td_oscillation(_result(omega_td=0.0099 * WAVE), WINDOW) == 0.0
    assert metrics.omega_td_oscillation(_result(omega_td=0.0101 * WAVE), WINDOW) > 1e6
    creeping = _result(omega_td=0.02 * (1.0 + 0.25 * WAVE))  # 0.02 rad/s ± 25 %: the ratio as for any speed
    assert metrics.omega_td_oscillation(creeping, WINDOW) == pytest.approx(0.25, rel=1e-12)


#: For each criterion, a run that breaks only what it judges (values chosen clear of every threshold:
#: ssi 0.2 gives a tracking RMS of 0.2/√2 ≈ 0.14 < 0.20).
TICKS = np.arange(0.0, DURATION, DT)
SAMPLES = np.arange(0.0, DURATION, CONTROLLER_DT)
TRIPS = {
    "stick-slip": dict(omega_bit=OMEGA_D * (1.0 + 0.2 * WAVE)),
    "poor tracking": dict(omega_bit=np.full_like(T, 0.7 * OMEGA_D)),
    "top-drive oscillation": dict(omega_td=OMEGA_D * (1.0 + 0.2 * WAVE)),
    "torque oscillation": dict(torque=TORQUE * (1.0 + 0.3 * WAVE)),
    "torque saturation": dict(limits={"voltage_limited": _in_window(TICKS, 0.08)}),
    "rate limiting": dict(limits={"rate_limited": _in_window(TICKS, 0.08)}),
    "solver failures": dict(log={"success": 1.0 - _in_window(SAMPLES, 0.08),
                                 "source": np.where(_in_window(SAMPLES, 0.08) > 0, "shifted plan", "nmpc").tolist()}),
    # failed solves 3 % (below their 5 %), all three handed to the fallback (above its 2 %)
    "fallback": dict(log={"success": 1.0 - _in_window(SAMPLES, 0.03),
                          "source": np.where(_in_window(SAMPLES, 0.03) > 0, "fallback soft-speed", "nmpc").tolist()}),
}


def test_the_passing_run_passes():
    assert verdict(metrics.all_metrics(_result(), WINDOW)) == PASS


@pytest.mark.parametrize("criterion", list(TRIPS))
def test_each_criterion_trips_alone(criterion):
    m = metrics.all_metrics(_result(**TRIPS[criterion]), WINDOW)
    assert failures(m) == (criterion,)
    assert verdict(m) == criterion


def test_every_criterion_has_a_trip_and_a_threshold():
    assert set(TRIPS) == {c.name for c in CRITERIA}
    assert {c.metric for c in CRITERIA} == set(Thresholds.__dataclass_fields__)


def test_thresholds_move_the_verdict_and_bad_ones_are_refused():
    m = metrics.all_metrics(_result(**TRIPS["stick-slip"]), WINDOW)  # ssi 0.2
    assert failures(m, Thresholds(ssi=0.25)) == ()
    assert failures(m, Thresholds(ssi=0.2)) == ("stick-slip",)  # at the threshold: fails
    for bad in (0.0, -1.0, math.nan, math.inf, True):
        with pytest.raises(ConfigError, match="verdict.ssi"):
            Thresholds(ssi=bad)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_nmpc_designed_on_the_2dof_fails_the_rig_on_the_rom_in_phase1_smooth():
    """The issue's case: the NMPC predicting with the 2-DOF keeps the ROM's bit below the stick–slip
    threshold (ssi 0.081 in `make demo`) while its top drive and surface torque swing ±55 % (measured
    0.55 and 0.55); the bit-only verdict called it smooth. On the 2-DOF it is designed on, it passes."""
    import plants
    from controllers.nmpc_setup import build_nmpc
    from plants.rom import reduce_plant
    from workbench.sim.loop import simulate
    from workbench.sim.scenarios import get_scenario, with_reference_speed

    scenario = get_scenario("phase1-smooth")
    design = plants.build_plant("two-dof", scenario.phase)
    rom = reduce_plant(plants.build_plant("multi-dof", scenario.phase), order=16, channels="torque")
    for plant, expected in ((rom, ("top-drive oscillation", "torque oscillation")), (design, ())):
        run_scenario = with_reference_speed(plant, scenario)
        result = simulate(plant, run_scenario, build_nmpc(plant, run_scenario, {}, model_plant=design))
        m = metrics.all_metrics(result, WINDOW)
        assert m["ssi"] < Thresholds().ssi  # the bit alone looks smooth on both
        assert set(expected) <= set(failures(m)), (failures(m), m)
        if not expected:
            assert failures(m) == ()
