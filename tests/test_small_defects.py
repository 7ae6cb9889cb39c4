"""Small defects found reading the code (issue 12, item 10), each with the behaviour it must have."""

import subprocess
import sys

import numpy as np
import pytest

import plants
from plants.validation import ConfigError
from workbench.sim.measurements import Measurements, MeasurementSpec
from workbench.sim.scenarios import get_scenario

pytestmark = pytest.mark.timeout(120)


def _ekf():
    from controllers.estimators import ExtendedKalman
    from controllers.prediction import PredictionModel

    plant = plants.build_plant("two-dof", 2)
    model = PredictionModel.from_plant(plant, 100e3, 0.05, 0.1, 0.02, None)
    return ExtendedKalman(model, sigma_speed=0.1, sigma_torque=1e3, sigma_current=50.0, sigma_mwd=0.2,
                          sigma_bit=2e3, sigma_td=500.0, sigma_disturbance=500.0)


def test_ekf_fuses_every_new_mwd_sample_even_a_repeated_value():
    """A stuck bit reads 0.0 at every MWD sample: each new sample (a new sample time) is fused once,
    a held one (same time) is not. The old test on the value dropped every repeated 0.0."""
    ekf = _ekf()
    m = Measurements(MeasurementSpec(mwd_period=0.5), 0.05)
    fused = []
    for k in range(40):  # 2 s: MWD samples at 0, 0.5, 1.0, 1.5 s, the bit stuck throughout
        y = m(k, {"omega_bit": 0.0, "omega_td": 0.0, "torque_surface": 0.0, "current": 0.0, "torque_td": 0.0})
        fused.append(ekf.new_mwd(y) is not None)
    assert [k for k, f in enumerate(fused) if f] == [0, 10, 20, 30]


def test_paper_figures_draw_every_plant_in_its_own_colour(tmp_path):
    """Seven plants (the palette has six): seven lines, seven distinct colours, none dropped."""
    from matplotlib.colors import to_rgba

    from workbench import plotting
    from workbench.sim.loop import simulate

    scenario = get_scenario("phase2-smooth")
    base = simulate(plants.build_plant("two-dof", 2), scenario, duration=1.0)
    results = {f"plant{i}": base for i in range(7)}
    lines = []
    original = plotting.new_figure

    def spy(*args, **kwargs):
        fig, axes = original(*args, **kwargs)
        lines.append(fig)
        return fig, axes

    plotting.new_figure = spy
    try:
        plotting.paper_figures(results, tmp_path, "phase2-smooth")
    finally:
        plotting.new_figure = original
    drawn = [line for line in lines[0].axes[0].get_lines() if line.get_label().startswith("plant")]
    assert len(drawn) == 7 and len({to_rgba(line.get_color()) for line in drawn}) == 7


def test_importing_and_plotting_leave_the_matplotlib_backend_alone(tmp_path):
    """A notebook's backend is not switched to Agg by importing the workbench or drawing its figures."""
    code = f"""
import matplotlib
matplotlib.use("svg")
import workbench.plotting, workbench.analysis.reduction, workbench.study.reporting, workbench.runs
from workbench.runs import simulate_and_write
simulate_and_write(["two-dof"], "phase2-smooth", {{}}, r"{tmp_path}", duration=1.0)
print(matplotlib.get_backend())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=100, check=True)
    assert out.stdout.strip().lower() == "svg"
    assert (tmp_path / "speeds.png").is_file()


def test_torque_channel_reduction_report_is_in_one_channel_set():
    """For a ROM balanced in the torque channels, the report's singular values are those of the
    drive-closed system (closed here by hand with the drive's linear gains, plants.drive, and
    python-control's hsvd), and σ_{r+1} <= measured per-unit error <= the bound 2·Σσ_{i>r} holds
    in those channels. (Before: singular values of the voltage channels, bound of the torque ones.)"""
    import control

    from plants.drive import Drive
    from plants.rom import NOMINAL_TORQUE, channel_scales, reduce_plant
    from workbench.analysis.reduction import reduction_report

    full = plants.build_plant("multi-dof", 2, {"n_dof": 40})
    rom = reduce_plant(full, 10, channels="torque")
    report = reduction_report(rom)
    sys_ = full.linear_part()
    g = Drive(full, 0.02).linear_gains()
    names = list(sys_.output_labels)
    k_x = g["omega_td"] * sys_.C[names.index("omega_td")] + g["current"] * sys_.C[names.index("current")]
    A = sys_.A + np.outer(sys_.B[:, 0], k_x)
    B = np.column_stack([sys_.B[:, 0] * g["torque"], sys_.B[:, 1]])
    C = sys_.C + np.outer(sys_.D[:, 0], k_x)
    D = np.column_stack([sys_.D[:, 0] * g["torque"], sys_.D[:, 1]])
    outputs = channel_scales(full, sys_)[1]
    inputs = np.array([NOMINAL_TORQUE, NOMINAL_TORQUE])
    unit = control.ss(A, B * inputs, C / outputs[:, None], D * inputs / outputs[:, None])
    by_hand = np.sort(np.real(control.hsvd(unit)))[::-1]
    hsv = np.array(report["hankel_singular_values"])
    assert hsv[:12] == pytest.approx(by_hand[:12], rel=1e-8)
    assert hsv[10] <= report["error_hinf_per_unit"] <= report["error_bound_per_unit"]
    assert report["error_bound_per_unit"] == pytest.approx(2 * hsv[10:].sum(), rel=1e-12)


def test_hankel_singular_values_that_are_not_numbers_are_refused(monkeypatch):
    """A Gramian eigenvalue below zero in floating point makes python-control return NaN singular
    values (seen once among the generated plant files): refused with the reason, so `linear` reports
    it in notes instead of printing NaN. (The NaN is injected: no small plant was found that does it.)"""
    import control

    from plants import rom
    from plants.rom import hankel_singular_values
    from plants.validation import ConfigError
    from workbench.analysis.linear import linear_report

    plant = plants.build_plant("multi-dof", 2, {"n_dof": 12})
    rom._hankel_values.cache_clear()  # computed afresh, with the injected NaN, and not kept for other tests
    monkeypatch.setattr(rom, "_hankel_values", rom._hankel_values.__wrapped__)
    real = control.hsvd
    monkeypatch.setattr(control, "hsvd", lambda sys: np.concatenate([real(sys)[:-1], [np.nan]]))
    with pytest.raises(ConfigError, match="1 of 24 Hankel singular values are not computable"):
        hankel_singular_values(plant)
    report = linear_report(plant)
    assert report["hankel_singular_values"] is None and "not computable" in report["notes"][0]
    assert len(report["natural_frequencies_hz"]) == 5


def test_a_run_shorter_than_the_metrics_window_says_so_and_records_the_window_used(tmp_path):
    """10 s of phase-2 stick–slip against the 40 s window: a ShortRunWarning, ``window_s`` = 10 in metrics.json,
    and the stick fraction is that of every sample of the written time series (|ω_bit| < 0.01 rad/s)."""
    import json

    from workbench.runs import ShortRunWarning, simulate_and_write

    with pytest.warns(ShortRunWarning, match=r"duration = 10 s: shorter than the metrics' 40 s window"):
        simulate_and_write(["two-dof"], "phase2-stick-slip", {}, tmp_path, controller="pi", duration=10.0,
                           plots=False)
    written = json.loads((tmp_path / "two-dof" / "metrics.json").read_text())
    assert written["config"]["metric_definitions"]["window_s"] == 10.0
    series = np.genfromtxt(tmp_path / "two-dof" / "timeseries.csv", delimiter=",", names=True)
    assert written["metrics"]["stick_fraction"] == pytest.approx(np.mean(np.abs(series["omega_bit"]) < 0.01), abs=1e-12)
    assert 0.1 < written["metrics"]["stick_fraction"] < 0.9  # a run that sticks and slips: the fraction tests something


def test_a_plant_with_its_own_string_is_told_the_scenarios_phase_does_not_apply(tmp_path):
    """The paper's scenarios carry a drilling phase (the 500 m or the 2000 m well); Well B, the published
    models, a plant file and a ROM of them keep their own string under it — their linear part is the same in both
    phases — and that is now said (a PhaseNotUsedWarning, one ``workbench: warning`` line), where it was silent;
    the paper's plants and a ROM of them follow the phase and say nothing."""
    import contextlib
    import io
    import warnings
    from pathlib import Path

    from workbench.cli import main
    from workbench.runs import PhaseNotUsedWarning, resolve

    def warned(names, scenario, overrides=None, files=()):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            _, built = resolve(names, scenario, dict(overrides or {}), list(files))
        return [str(w.message) for w in seen if issubclass(w.category, PhaseNotUsedWarning)], built

    for scenario, depth in (("phase1-smooth", 500), ("phase2-stick-slip", 2000)):
        messages, _ = warned(["aarsnes-shor-well-b"], scenario)
        assert len(messages) == 1 and "'aarsnes-shor-well-b' has its own string" in messages[0], messages
        assert f"phase {scenario[5]} of scenario {scenario!r} (the paper's {depth} m well)" in messages[0]
    cheng = [warned(["cheng-4dof"], s)[1]["cheng-4dof"].linear_part().A for s in ("phase1-smooth", "phase2-smooth")]
    assert np.array_equal(cheng[0], cheng[1])  # the phase did not apply: the claim the warning makes
    paper = [warned(["two-dof"], s)[1]["two-dof"].linear_part().A for s in ("phase1-smooth", "phase2-smooth")]
    assert not np.array_equal(paper[0], paper[1])  # ... and the paper's plant does follow it
    assert warned(["two-dof", "multi-dof"], "phase2-smooth", {"n_dof": 20})[0] == []
    assert warned(["rom"], "phase2-smooth", {"rom.order": 6, "n_dof": 20})[0] == []  # a ROM of the paper's string
    assert len(warned(["rom"], "phase2-smooth", {"rom.order": 6, "rom.of": "cheng-4dof"})[0]) == 1
    plant_file = Path(__file__).resolve().parent.parent / "studies" / "plant_files" / "pipe-hwdp-collars.toml"
    assert "'pipe-hwdp-collars' has its own string" in warned([], "phase2-smooth", files=[plant_file])[0][0]
    assert warned(["cheng-4dof"], "cheng-stick-slip")[0] == []  # its own scenario has no phase

    def cli(duration):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            status = main(["simulate", "--plant", "cheng-4dof", "--scenario", "phase2-smooth", "--set", "torque=1e4",
                           "--duration", duration, "--no-plots", "--out", str(tmp_path / "run")])
        return status, err.getvalue().splitlines()

    status, err = cli("0.2")
    lines = [line for line in err if "has its own string" in line]
    assert status == 0 and len(lines) == 1 and lines[0].startswith("workbench: warning: plant 'cheng-4dof'"), err
    status, err = cli("1e12")  # refused (too long to record) after the plant was built: the error line alone
    assert status == 2 and len(err) == 1 and err[0].startswith("workbench: error: "), err


@pytest.mark.parametrize("first, second", [("wob_kN=80", "wob=50000"), ("omega_rpm=60", "omega_d=5"),
                                           ("torque_kNm=8", "torque=9000")])
def test_two_keys_of_one_scenario_setting_are_refused_not_one_dropped(tmp_path, first, second):
    """`--set wob_kN=80 --set wob=50000` ran at 50 kN, the 80 kN typed first lost without a word."""
    from workbench.overrides import parse_assignments
    from workbench.sim.scenarios import apply_scenario_overrides

    (a, va), (b, vb) = (item.split("=") for item in (first, second))
    both = parse_assignments([first, second])
    with pytest.raises(ConfigError, match=f"{a} = {va} and {b} = {vb}: both set the scenario's "):
        apply_scenario_overrides(get_scenario("phase2-stick-slip"), both)
    for one in ({a: both[a]}, {b: both[b]}):  # either alone is taken
        assert apply_scenario_overrides(get_scenario("phase2-stick-slip"), one) != get_scenario("phase2-stick-slip")
    proc = subprocess.run([sys.executable, "-m", "workbench", "simulate", "--plant", "two-dof", "--scenario",
                           "phase2-stick-slip", "--set", first, "--set", second, "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and f"{a} = {va} and {b} = {vb}" in lines[0], proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name, settings, named", [
    ("soft-speed", {"k": 6.0, "kp": 2e3}, "controller.k = 6.0 and controller.kp = 2000.0: both set K_p"),
    ("soft-speed", {"f_t": 0.3, "ki": 1e3}, "controller.f_t = 0.3 and controller.ki = 1000.0: both set K_i"),
    ("soft-speed", {"impedance": 500.0, "kp": 2e3}, "controller.impedance = 500.0 and controller.kp = 2000.0"),
    ("pi", {"impedance": 500.0, "kp": 2e3}, "controller.impedance = 500.0 and controller.kp = 2000.0"),
    ("soft-torque", {"impedance": 500.0, "kp": 2e3, "z_st": 1e3}, "controller.impedance = 500.0: not used"),
])
def test_two_settings_of_one_gain_are_refused_not_one_dropped(name, settings, named):
    """`--set controller.k=6 --set controller.kp=2000` ran K_p = 2000 and reported k = 4 (the rule's default)."""
    from controllers import build_controller

    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant("two-dof", 2)
    with pytest.raises(ConfigError, match=named.replace("(", r"\(").replace(".", r"\.")):
        build_controller(name, plant, scenario, settings)
    for key in settings:  # each alone is taken
        build_controller(name, plant, scenario, {key: settings[key]})


def test_soft_speed_with_its_gains_given_reports_the_rules_equivalents():
    """Given K_p and K_i, the config's k and f_t are the rule's values that give them: built again from that
    k and f_t, the law is the same (K_p = k·Z, K_i = (2π·f_t)²·J_td)."""
    from controllers import build_controller

    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant("two-dof", 2)
    given = build_controller("soft-speed", plant, scenario, {"kp": 2e3, "ki": 1.5e3}).config()
    assert given["kp"] == 2e3 and given["ki"] == 1.5e3
    again = build_controller("soft-speed", plant, scenario, {"k": given["k"], "f_t": given["f_t"]}).config()
    assert again["kp"] == pytest.approx(2e3, rel=1e-12) and again["ki"] == pytest.approx(1.5e3, rel=1e-12)
    assert build_controller("soft-speed", plant, scenario, {}).config()["k"] == 4.0  # the rule's default
    torque_driven = plants.build_plant("navarro-lopez-2dof", None)  # no pipe, no Z: k has no equivalent
    assert build_controller("soft-speed", torque_driven, get_scenario("navarro-lopez-smooth"),
                            {"kp": 2e3}).config()["k"] is None
    # soft-torque with Z_st and K_p given uses no Z: it builds on a plant without one (it was refused)
    assert build_controller("soft-torque", torque_driven, get_scenario("navarro-lopez-smooth"),
                            {"z_st": 1e3, "kp": 2e3}).config()["z_st"] == 1e3


def test_linear_says_when_the_plant_has_fewer_modes_than_asked(capsys):
    """`linear --modes 50` on the 2-DOF printed its one frequency as if it were the 50 asked, and "first 10 of 4"
    Hankel values. The one: √(k·(1/J_td + 1/J_b))/2π of Table 2's J_td = 2122.3, J_b = 529 kg·m², k = 473 N·m/rad."""
    import json
    import math

    from workbench import cli

    assert cli.main(["linear", "--plant", "two-dof", "--scenario", "phase2-smooth", "--modes", "50", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    expected = math.sqrt(473.0 * (1 / 2122.3 + 1 / 529.0)) / (2 * math.pi)
    assert len(report["natural_frequencies_hz"]) == 1
    assert report["natural_frequencies_hz"][0] == pytest.approx(expected, rel=1e-12)
    assert "natural_frequencies_hz: 1 of the 50 asked, all the plant has" in report["notes"]
    assert cli.main(["linear", "--plant", "two-dof", "--scenario", "phase2-smooth", "--modes", "1"]) == 0
    text = capsys.readouterr().out
    assert "Hankel singular values (per unit, all 4)" in text and "asked" not in text


@pytest.mark.parametrize("plant, extra", [("two-dof", []), ("multi-dof", ["--set", "n_dof=20"])])
def test_stability_says_how_many_of_the_modes_it_lists(capsys, plant, extra):
    """The text listed the eight least damped modes as if they were all (the 200-DOF has 199)."""
    import json

    from workbench import cli

    argv = ["stability", "--plant", plant, "--scenario", "phase2-stick-slip", "--controller", "soft-speed", *extra]
    assert cli.main([*argv, "--json"]) == 0
    n = len(json.loads(capsys.readouterr().out)["torsional_modes"])
    assert cli.main(argv) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "torsional modes" in x)
    assert (f"(the first 8 of {n}, all in --json)" if n > 8 else f"(all {n})") in line and line.count(" (0") == min(n, 8)


def test_duration_given_twice_is_refused(tmp_path, capsys):
    """`--duration 5 --set duration=10` ran 5 s and recorded the scenario's duration as 10 s."""
    from workbench import cli

    assert cli.main(["simulate", "--plant", "two-dof", "--scenario", "phase2-smooth", "--duration", "5", "--set",
                     "duration=10", "--out", str(tmp_path / "out"), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--duration 5 and --set duration=10: both set the run's length" in err[0], err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, message", [
    (["reduce", "--order", "2", "--set", "wob_kN=50"], "--set wob_kN: `workbench reduce` does not use it"),
    (["linear", "--set", "duration=3"], "--set duration: `workbench linear` does not use it"),
    (["stability", "--controller", "pi", "--set", "setpoint_ramp=4"],
     "--set setpoint_ramp: `workbench stability` does not use it"),
    (["export-nmpc", "--set", "drive.voltage_limit=500"],
     "--set drive.voltage_limit: the NMPC takes the drive's limits as its own settings; expected --set "
     "controller.voltage_limit"),
])
def test_an_analysis_refuses_the_settings_it_does_not_use(tmp_path, capsys, argv, message):
    """Each ran without a word and without the setting: a reduction does not depend on the WOB, an analysis at
    the operating point on the run's length or set-point ramp, and the exported NMPC dropped drive.* keys."""
    from workbench import cli

    out = ["--out", str(tmp_path / "out")] if argv[0] in ("reduce", "export-nmpc") else []
    assert cli.main([argv[0], "--plant", "two-dof", "--scenario", "phase2-smooth", *argv[1:], *out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("option, value, expected", [("--plant", "two-dof,,multi-dof", "NAME[,NAME...]"),
                                                     ("--plant", "two-dof,", "NAME[,NAME...]"),
                                                     ("--profiles", "1,,2", "T1,T2,... [s]")])
def test_an_empty_item_in_a_comma_list_is_refused_not_skipped(tmp_path, capsys, option, value, expected):
    """`--plant two-dof,,multi-dof` ran the two plants and skipped the empty name without a word."""
    from workbench import cli

    plant = value if option == "--plant" else "aarsnes-shor-well-b"
    argv = ["simulate", "--plant", plant, "--scenario", "aarsnes-shor-startup", "--controller", "pi",
            "--out", str(tmp_path / "out"), *(["--profiles", value] if option == "--profiles" else [])]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{option} {value!r}: an empty item between commas; expected {expected}" in err[0], err
    assert not (tmp_path / "out").exists()
