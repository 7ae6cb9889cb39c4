"""Balanced truncation: the Hankel bounds, stability, tolerance → order, and the ROM's physics."""

import numpy as np
import pytest

import plants
from plants.rom import channel_scales, hankel_singular_values, order_for_tolerance, per_unit, reduce_plant
from plants.validation import ConfigError
from tests.conftest import paper_run
from workbench import metrics
from workbench.cli import main
from workbench.reduction import hinf_error
from workbench.scenarios import get_scenario
from workbench.simulate import simulate

SMALL = plants.build_plant("multi-dof", 2, {"n_dof": 30})  # 60 states: H∞ norms in milliseconds


@pytest.mark.parametrize("order", [2, 4, 8, 12, 20])
def test_hankel_bounds_hold(order):
    """σ_{r+1} <= ‖G − G_r‖∞ <= 2·Σ_{i>r} σ_i (per-unit channels). Slack 1e-6 relative: the
    H∞ norm is computed by slycot ab13dd to 1e-10 and the HSVs by a Cholesky-based SVD."""
    rom = reduce_plant(SMALL, order)
    full, reduced = SMALL.linear_part(), rom.linear_part()
    scales = channel_scales(SMALL, full)
    error = hinf_error(per_unit(full, *scales), per_unit(reduced, *scales))
    hsv = hankel_singular_values(SMALL)
    assert hsv[order] * (1 - 1e-6) <= error <= 2 * hsv[order:].sum() * (1 + 1e-6)
    assert rom.error_bound() == pytest.approx(2 * hsv[order:].sum(), rel=1e-12)
    assert np.max(np.linalg.eigvals(reduced.A).real) < 0  # balanced truncation preserves stability
    assert reduced.input_labels == full.input_labels and reduced.output_labels == full.output_labels


def test_tolerance_gives_the_smallest_order_meeting_it():
    hsv = hankel_singular_values(SMALL)
    norm = 10.0
    for tolerance in (0.5, 0.1, 0.01):
        r = order_for_tolerance(hsv, norm, tolerance)
        assert 2 * hsv[r:].sum() <= tolerance * norm < 2 * hsv[r - 1 :].sum()
    rom = reduce_plant(SMALL, tolerance=0.05)
    import control

    full_norm = float(control.norm(per_unit(SMALL.linear_part(), *channel_scales(SMALL, SMALL.linear_part())), p="inf"))
    assert rom.error_bound() <= 0.05 * full_norm
    assert 2 * hsv[rom.order - 1 :].sum() > 0.05 * full_norm


@pytest.mark.slow
@pytest.mark.parametrize("scenario_name", ["phase1-stick-slip", "phase2-stick-slip"])
def test_rom_of_order_16_reproduces_the_200_dof_stick_slip(scenario_name):
    """Within 2 % (stick fraction 0.01 absolute) of the full model: measured 0.0–0.4 %."""
    scenario = get_scenario(scenario_name)
    full = paper_run("multi-dof", scenario_name)
    rom = simulate(reduce_plant(plants.build_plant("multi-dof", scenario.phase), 16), scenario)
    for metric in (metrics.ssi, metrics.omega_bit_peak_ratio, metrics.period):
        assert metric(rom) == pytest.approx(metric(full), rel=0.02), metric.__name__
    assert abs(metrics.stick_fraction(rom) - metrics.stick_fraction(full)) <= 0.01
    assert np.all(rom["omega_bit"][rom["stuck"] == 1.0] == 0.0)  # the exact bit is kept


def test_bad_reductions():
    n = SMALL.linear_part().nstates
    for order in (0, -3, n, n + 5, 2.5):
        with pytest.raises(ConfigError, match=f"rom.order = {order!r}: expected an integer from 1 to {n - 1}"):
            reduce_plant(SMALL, order)
    for tolerance in (0.0, -1.0):
        with pytest.raises(ConfigError, match="rom.tolerance"):
            reduce_plant(SMALL, tolerance=tolerance)
    free = plants.build_plant("navarro-lopez-2dof", None, {"top_drive.damping": 0.0, "bit.damping": 0.0})
    with pytest.raises(ConfigError, match="rigid-body mode"):
        reduce_plant(free, 2)


@pytest.mark.parametrize("args, words", [
    (["--order", "0"], "rom.order = 0"),
    (["--order", "400"], "rom.order = 400"),
    (["--tolerance", "0"], "rom.tolerance = 0.0"),
    (["--order", "3", "--tolerance", "0.1"], "exactly one of --order"),
])
def test_reduce_command_errors(args, words, tmp_path, capsys):
    status = main(["reduce", "--plant", "multi-dof", "--scenario", "phase2-smooth", *args, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1 and words in err


def test_reduce_command_writes_the_report(tmp_path, capsys):
    import json

    status = main(["reduce", "--plant", "multi-dof", "--scenario", "phase2-smooth", "--set", "n_dof=30",
                   "--order", "8", "--out", str(tmp_path)])
    assert status == 0
    report = json.loads((tmp_path / "reduction.json").read_text())
    assert report["order"] == 8 and report["full_order"] == 60
    hsv = np.array(report["hankel_singular_values"])
    assert report["error_bound_per_unit"] == pytest.approx(2 * hsv[8:].sum())
    assert hsv[8] * (1 - 1e-6) <= report["error_hinf_per_unit"] <= report["error_bound_per_unit"]
    for channel in ("torque_friction->omega_bit", "voltage->omega_bit", "torque_friction->torque_surface"):
        c = report["channels"][channel]
        assert c["relative"] == pytest.approx(c["hinf_error"] / c["hinf_norm"])
    assert (tmp_path / "bode.png").stat().st_size > 10_000
    assert (tmp_path / "hankel_singular_values.png").stat().st_size > 10_000
