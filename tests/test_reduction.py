"""Balanced truncation: the Hankel bounds, stability, tolerance → order, and the ROM's physics."""

import re

import control
import numpy as np
import pytest

import plants
from plants.rom import channel_scales, hankel_singular_values, order_for_tolerance, per_unit, reduce_plant
from plants.validation import ConfigError
from tests.conftest import paper_run
from workbench.analysis import metrics
from workbench.analysis.reduction import hinf_error
from workbench.cli import main
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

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


@pytest.mark.timeout(120)
def test_an_order_past_the_minimal_realisation_is_refused_and_the_minimal_one_is_the_full_model():
    """Balanced truncation keeps at most the states of the realisation slycot's ab09ad finds numerically
    minimal (122 of the 80-DOF chain's 160 here): a larger order, or a tolerance that asks for one, is
    refused naming that order (before, ab09ad cut the order itself and python-control failed on the
    matrices' sizes: an internal error). The ROM of that order is the full model to the noise floor: per-unit
    H∞ error 2.4e-10 of ‖G‖∞ measured (bound 1e-8); at 60 states it is 3.0e-5."""
    import control

    full = plants.build_plant("multi-dof", 2, {"n_dof": 80})
    with pytest.raises(ConfigError, match=r"rom\.order = 159: .*numerically minimal at \d+ states") as refused:
        reduce_plant(full, 159)
    minimal = int(re.search(r"minimal at (\d+) states; expected an order from 1 to \1$", str(refused.value)).group(1))
    assert 60 < minimal < 159
    with pytest.raises(ConfigError, match=rf"rom\.tolerance = 1e-14 asks for \d+ states: .*minimal at {minimal} states"):
        reduce_plant(full, tolerance=1e-14)
    scales = channel_scales(full, full.linear_part())
    unit = per_unit(full.linear_part(), *scales)
    error = hinf_error(unit, per_unit(reduce_plant(full, minimal).linear_part(), *scales))
    assert error <= 1e-8 * control.norm(unit, p="inf")


def test_a_reduction_to_an_order_does_not_compute_the_hankel_values_twice(monkeypatch):
    """slycot's truncation computes the Hankel values itself; python-control's hsvd (the slower part at 1000
    states: 41 s of 56) is called only for the values or a tolerance. The ROM is the same either way: its
    matrices equal those of a reduction made after the values were computed."""
    import control

    from plants import rom

    full = plants.build_plant("multi-dof", 2, {"n_dof": 13})  # (a chain no other test reduces: nothing cached)
    computed = []
    real = control.hsvd
    monkeypatch.setattr(control, "hsvd", lambda sys: computed.append(sys.nstates) or real(sys))
    first = reduce_plant(full, 6).linear_part()
    assert computed == []
    hankel_singular_values(full)
    assert computed == [26]
    rom._reduced_linear.cache_clear()
    again = reduce_plant(full, 6).linear_part()
    assert all(np.array_equal(getattr(first, m), getattr(again, m)) for m in "ABCD")
    reduce_plant(full, tolerance=0.05)
    assert computed == [26]  # (kept: one computation serves the tolerance too)


def test_hankel_values_of_the_truncation_that_are_not_numbers_are_refused(monkeypatch):
    """As python-control's (tests/test_small_defects.py), slycot's own, checked where it truncates."""
    from plants import rom

    full = plants.build_plant("multi-dof", 2, {"n_dof": 11})
    real = rom.ab09ad
    monkeypatch.setattr(rom, "ab09ad", lambda *a, **k: (*real(*a, **k)[:4], np.array([1.0, np.nan])))
    with pytest.raises(ConfigError, match="1 of 2 Hankel singular values are not computable"):
        reduce_plant(full, 4)


def test_a_tolerance_no_reduction_meets_is_refused_with_the_smallest_bound():
    """The 2-DOF's four states: the bound with three is 2·σ_4, above 1e-12 of ‖G‖∞; refused saying so
    (before: "rom.order = 4", an order the user never asked for)."""
    two = plants.build_plant("two-dof", 2)
    hsv = hankel_singular_values(two)
    with pytest.raises(ConfigError, match=r"rom\.tolerance = 1e-12: no reduced model of plant 'two-dof' meets it "
                                          r"\(with 3 states.*the bound is (\S+) of") as refused:
        reduce_plant(two, tolerance=1e-12)
    import control

    norm = control.norm(per_unit(two.linear_part(), *channel_scales(two, two.linear_part())), p="inf")
    assert float(re.search(r"the bound is (\S+) of", str(refused.value)).group(1)) == pytest.approx(
        2 * hsv[3] / norm, rel=1e-3)


@pytest.mark.parametrize("args, words", [
    (["--order", "0"], "--order = 0: expected an integer from 1 to 399"),
    (["--order", "400"], "--order = 400"),
    (["--order", "200"], "--order = 200: balanced truncation (slycot ab09ad) finds the realisation of plant "
                         "'multi-dof' (command channels) numerically minimal at"),
    (["--tolerance", "0"], "--tolerance = 0.0"),
    (["--tolerance", "1e-14"], "--tolerance = 1e-14 asks for"),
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


def test_the_report_gives_the_steady_gains_of_the_full_plant_and_the_rom():
    """The 2-DOF's steady gains by hand (MODEL.md §3, no friction but the input): at rest in speed the motor's
    V = R·i + K·n·ω and K·n·i = (c_td + c_b)·ω, the spring carries c_b·ω, so ω/V = K·n/(R·(c_td + c_b) + (K·n)²)
    and T_surface/V = c_b·ω/V; a friction torque T_f at the bit with V = 0 gives
    ω/T_f = −1/((K·n)²/R + c_td + c_b) and T_surface/T_f = 1 + c_b·ω/T_f. The ROM's steady gains are
    python-control's ``dcgain`` of its linear part; the per-unit error scales by the nominal 10 rad/s command (K·n·10 V) and
    10 kN·m of friction over 10 rad/s and 10 kN·m."""
    from workbench.analysis.reduction import reduction_report

    full = plants.build_plant("two-dof", 2)
    kn, r, c_td, c_b = 6.0 * 7.2, 0.01, 425.0, 40.0
    per_volt = kn / (r * (c_td + c_b) + kn ** 2)
    per_friction = -1.0 / (kn ** 2 / r + c_td + c_b)
    exact = {"voltage->omega_bit": per_volt, "voltage->torque_surface": c_b * per_volt,
             "torque_friction->omega_bit": per_friction, "torque_friction->torque_surface": 1.0 + c_b * per_friction}
    rom = reduce_plant(full, 3)
    report = reduction_report(rom)
    s = rom.linear_part()
    steady = np.asarray(control.dcgain(s))  # python-control's, not the code's own solve
    outputs = list(s.output_labels)
    for channel, value in exact.items():
        c = report["channels"][channel]
        inp, out = channel.split("->")
        j, i = (0 if inp == "voltage" else 1), outputs.index(out)
        assert c["steady_gain_full"] == pytest.approx(value, rel=1e-11)  # measured within 1.6e-12
        assert c["steady_gain_rom"] == pytest.approx(steady[i, j], rel=1e-12)  # measured equal (round-off margin)
        scale = (kn * 10.0 if inp == "voltage" else 1e4) / (10.0 if out == "omega_bit" else 1e4)
        assert c["steady_error_per_unit"] == pytest.approx(abs(steady[i, j] - value) * scale, rel=1e-6)


@pytest.mark.timeout(120)
def test_a_rom_whose_steady_gains_are_off_is_flagged_with_what_to_try(tmp_path, capsys):
    """The 100-disk chain's ROM 16 balanced in the dc-motor's voltage channel: its steady surface torque per
    volt is 10.0 against 0.92 (0.39 per unit, measured); balanced with the current loop closed, 0.0042 per unit
    at order 16 on the 200-DOF. The 50-disk chain's ROM 8 in the voltage channel stays within 0.032: silent."""
    common = ["reduce", "--plant", "multi-dof", "--scenario", "phase2-smooth", "--out", str(tmp_path)]
    assert main([*common, "--set", "n_dof=100", "--order", "16"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("workbench: warning: the ROM's steady gain of voltage->torque_surface is ")
    assert "per unit (more than 0.05)" in err[0] and "try --channels torque" in err[0]
    assert main([*common, "--set", "n_dof=50", "--order", "8"]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.timeout(120)
def test_a_run_on_a_rom_whose_steady_gains_are_off_says_so_after_the_run(tmp_path, capsys):
    """`--plant rom` in the voltage channel (the default) on the 100-disk chain: one warning line, after the run's
    output; the torque-balanced ROM runs silent; an input then refused gets its error line alone."""
    common = ["simulate", "--plant", "rom", "--set", "rom.order=16", "--set", "n_dof=100", "--scenario",
              "phase2-smooth", "--duration", "41", "--no-plots", "--out", str(tmp_path)]
    assert main(common) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("workbench: warning: plant 'rom' (order 16 of 'multi-dof', command "
                                               "channels): the ROM's steady gain of voltage->torque_surface is ")
    assert "(try rom.channels = torque: balanced with the drive's current loop closed" in err[0]
    assert main([*common, "--set", "rom.channels=torque"]) == 0
    assert capsys.readouterr().err == ""
    assert main([*common, "--controller", "soft-speed", "--set", "controller.k=-1"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == ["workbench: error: controller.k = -1: expected a finite "
                                                            "number >= 0"]


def _drive_closed_static_gain(plant, reference_plant):
    """Static gain from (torque command, friction) to (ω_td, ω_bit) with the current loop closed — by
    the drive's own linear gains (plants.drive), not the reduction's copy of them under test."""
    from plants.drive import Drive

    s = plant.linear_part()
    names = list(s.output_labels)
    gains = Drive(reference_plant, 0.01).linear_gains()  # default τ_c = 0.02 s, as rom.channels = torque
    g_t, kappa = gains["torque"], np.zeros(len(names))
    kappa[names.index("omega_td")] = gains["omega_td"]
    kappa[names.index("current")] = gains["current"]
    A, B, C, D = (np.asarray(m, dtype=float) for m in (s.A, s.B, s.C, s.D))
    k = kappa @ C
    gain = (C + np.outer(D[:, 0], k)) @ np.linalg.solve(-(A + np.outer(B[:, 0], k)),
                                                        np.column_stack([B[:, 0] * g_t, B[:, 1]]))
    return gain[[names.index("omega_td"), names.index("omega_bit")]]


def test_torque_channel_rom_keeps_the_drive_closed_static_gain():
    """The current loop turns the dc-motor into a torque source: balanced in its voltage channel,
    ROM 20 of the 200-DOF misses the torque → speed static gain by 20 % (measured); balanced with the
    drive closed, within 1 % (measured 0.47 %). Both reopen to plants with the full model's inputs."""
    full = plants.build_plant("multi-dof", 2)
    exact = _drive_closed_static_gain(full, full)
    errors = {}
    for channels in ("command", "torque"):
        rom = reduce_plant(full, 20, channels=channels)
        errors[channels] = float(np.max(np.abs(_drive_closed_static_gain(rom, full) - exact) / np.abs(exact)))
        assert rom.linear_part().input_labels == full.linear_part().input_labels
        assert np.max(np.linalg.eigvals(rom.linear_part().A).real) < 0
    assert errors["torque"] < 0.01
    assert errors["command"] > 0.1


def test_torque_channel_hankel_bound_holds():
    """The a-priori bound in the torque channels: ‖G_d − G_d,r‖∞ <= 2·Σ_{i>r} σ_i, G_d the drive-closed system."""
    from plants.rom import _balanced

    for order in (4, 12):
        rom = reduce_plant(SMALL, order, channels="torque")
        _, scales, unit, hsv, loop = _balanced(SMALL, "torque")
        reduced_closed = _closed_again(rom, loop)
        error = hinf_error(unit, per_unit(reduced_closed, *scales))
        assert hsv[order] * (1 - 1e-6) <= error <= 2 * hsv[order:].sum() * (1 + 1e-6)


def _closed_again(rom, loop):
    """The reduced plant with its current loop closed again (what was balanced)."""
    import control

    g_t, kappa = loop
    s = rom.linear_part()
    A, B, C, D = (np.asarray(m, dtype=float) for m in (s.A, s.B, s.C, s.D))
    k = kappa @ C
    return control.ss(A + np.outer(B[:, 0], k), np.column_stack([B[:, 0] * g_t, B[:, 1]]),
                      C + np.outer(D[:, 0], k), np.column_stack([D[:, 0] * g_t, D[:, 1]]))
