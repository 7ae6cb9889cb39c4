"""Metrics (MODEL.md §7) on signals whose values are known in closed form."""

import math

import numpy as np
import pytest

from workbench.analysis import metrics
from workbench.sim.result import SimResult


def _result(t, omega_bit, omega_d=10.0, events=None, **extra):
    signals = {"omega_bit": omega_bit, "omega_td": np.full_like(t, omega_d), **extra}
    signals.setdefault("torque_surface", np.zeros_like(t))
    signals.setdefault("torque_td", np.zeros_like(t))
    ev = np.zeros((0, 2)) if events is None else np.asarray(events, dtype=float)
    return SimResult(t, signals, ev, {}, omega_d)


def test_ssi_of_a_sinusoid():
    t = np.linspace(0, 100, 100001)
    r = _result(t, 10 + 4 * np.sin(2 * np.pi * 0.5 * t))
    assert metrics.ssi(r) == pytest.approx(0.4, rel=1e-6)
    assert metrics.omega_bit_peak_ratio(r) == pytest.approx(1.4, rel=1e-6)
    assert metrics.tracking_rms(r) == pytest.approx(4 / math.sqrt(2), rel=1e-4)


def test_ssi_of_a_bit_turning_backwards_on_average_is_infinite():
    """mean ω_bit = −2 rad/s: (max − min)/(2·mean) would be −1.5, which an ssi threshold would pass."""
    t = np.linspace(0, 100, 100001)
    assert metrics.ssi(_result(t, -2 + 6 * np.sin(2 * np.pi * 0.5 * t))) == math.inf
    assert metrics.ssi(_result(t, np.zeros_like(t))) == math.inf


def test_stick_fraction_and_period_from_events():
    t = np.linspace(0, 100, 10001)
    stuck = (t % 5.0) < 1.0  # stuck 1 s in every 5 s
    r = _result(t, np.where(stuck, 0.0, 12.5), events=[[5.0 * i, 1] for i in range(21)])
    assert metrics.stick_fraction(r) == pytest.approx(0.2, abs=2e-3)
    assert metrics.period(r) == pytest.approx(5.0)
    assert math.isnan(metrics.period(_result(t, np.full_like(t, 10.0))))


def test_settling_time_and_energy():
    t = np.linspace(0, 100, 10001)
    r = _result(t, 10 * (1 - np.exp(-t / 5)), torque_td=np.full_like(t, 2.0))
    assert metrics.settling_time(r) == pytest.approx(5 * math.log(20), abs=0.011)  # e^{-t/5} = 0.05
    assert metrics.energy_in(r) == pytest.approx(2.0 * 10.0 * 40.0, rel=1e-9)
    assert metrics.settling_time(_result(t, np.full_like(t, 3.0))) == math.inf
    r2 = _result(t, 10 + np.where(t > 20, 0.0, 5.0))
    assert metrics.settling_time(r2) == pytest.approx(20.01, abs=1e-9)
    assert metrics.torque_surface_range(_result(t, t, torque_surface=np.sin(t))) == pytest.approx(2.0, abs=1e-6)
