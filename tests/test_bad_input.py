"""Bad input: one line naming the field, the value and what was expected; exit status 2."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import plants
from controllers import OpenLoop
from workbench.cli import main
from workbench.sim.loop import SimulationError, simulate
from workbench.sim.scenarios import get_scenario

CASES = [
    # (extra arguments, words the message must contain)
    (["--set", "top_drive.inertia=nan"], ["top_drive.inertia", "nan", "finite"]),
    (["--set", "bit.inertia=0"], ["bit.inertia", "0", "> 0"]),
    (["--set", "top_drive.inertia=abc"], ["top_drive.inertia", "abc", "number"]),
    (["--set", "string.stiffness=-3"], ["string.stiffness", "-3", "> 0"]),
    (["--plant", "multi-dof", "--set", "string.length=0"], ["string.length", "0", "> 0"]),
    (["--set", "bit.radius=-0.1"], ["bit.radius", "-0.1", "> 0"]),
    (["--set", "wob_kN=-5"], ["wob_kN", "-5", "> 0"]),
    (["--set", "wob=inf"], ["wob", "inf", "finite"]),
    (["--set", "bit.damping=-1"], ["bit.damping", "-1", ">= 0"]),
    (["--plant", "multi-dof", "--set", "string.kv_damping=-0.1"], ["string.kv_damping", "-0.1", ">= 0"]),
    (["--set", "friction.mu_coulomb=0.9"], ["friction.mu_coulomb", "0.9", "mu_static"]),
    (["--plant", "three-dof"], ["plant", "three-dof", "two-dof"]),
    (["--scenario", "nope"], ["scenario", "nope", "phase1-smooth"]),
    (["--set", "foo=1"], ["foo", "unknown", "top_drive.inertia"]),
    (["--set", "n_dof=100"], ["n_dof", "unknown"]),  # two-dof has no n_dof
    (["--plant", "multi-dof", "--set", "n_dof=2"], ["n_dof", "2", ">= 3"]),
    (["--dt", "0.5", "--record-interval", "0.5"], ["dt", "0.5", "expected dt <="]),
    (["--plant", "multi-dof", "--dt", "0.02", "--record-interval", "0.02"], ["dt", "0.02", "expected dt <= 0.0114"]),
    (["--controller", "pid"], ["controller", "pid", "open-loop"]),
    (["--set", "top_drive.kind=steam"], ["top_drive.kind", "steam", "dc-motor"]),
    (["--set", "omega_rpm"], ["omega_rpm", "KEY=VALUE"]),
    (["--record-interval", "0.0015"], ["--record-interval 0.0015 s", "multiple of --dt 0.001 s (the default)"]),
    # the default record interval named as the default, not as if typed
    (["--dt", "0.003"], ["--record-interval 0.01 s (the default)", "multiple of --dt 0.003 s"]),
    (["--dt", "0"], ["--dt 0", "> 0"]),
    (["--controller", "pi", "--set", "controller.kp=-1"], ["controller.kp", "-1", ">= 0"]),
    (["--controller", "soft-speed", "--set", "controller.k=-4"], ["controller.k", "-4", ">= 0"]),
    (["--controller", "pi", "--set", "controller.dt=0"], ["controller.dt", "0", "> 0"]),
    (["--controller", "pi", "--set", "controller.dt=0.0015"], ["controller.dt", "0.0015", "multiple"]),
    (["--controller", "soft-speed", "--set", "controller.gain=3"], ["controller.gain", "valid", "kp"]),
    (["--controller", "z-torque", "--set", "controller.torque_limit=0"], ["controller.torque_limit", "0", "> 0"]),
    (["--controller", "open-loop", "--set", "controller.kp=1"], ["controller.kp", "open-loop"]),
    (["--controller", "pi", "--set", "top_drive.kind=speed"], ["speed", "torque-commanded"]),
    (["--controller", "pi", "--set", "drive.voltage_limit=-5"], ["drive.voltage_limit", "-5", "> 0"]),
    (["--controller", "pi", "--set", "drive.slew=5"], ["drive.slew", "drive.torque_rate_limit"]),
    (["--duration", "-1"], ["duration", "-1", "> 0"]),
    # A remainder after the last record was simulated and not recorded; under half a step, nothing was run.
    (["--duration", "12.345"], ["--duration 12.345 s", "whole multiple of --record-interval 0.01 s (the default)"]),
    (["--duration", "0.0004"], ["--duration 0.0004 s", "whole multiple of --record-interval 0.01 s (the default)"]),
    (["--duration", "1.5", "--record-interval", "1"], ["--duration 1.5 s", "--record-interval 1 s:"]),
    # The bit turns forward: the metrics (ssi, peak ratio, settling band) are relative to a positive ω_D.
    (["--set", "omega_rpm=-60"], ["omega_rpm", "-60", "> 0"]),
    (["--set", "omega_d=0"], ["omega_d", "0", "> 0"]),
    (["--plant", "navarro-lopez-2dof", "--scenario", "navarro-lopez-smooth", "--set", "torque_kNm=-6"],
     ["torque_kNm", "-6", "> 0"]),
    # The NMPC's settings (issue 5): horizon, positivity of weights, infeasible bounds, unknown names.
    (["--controller", "nmpc", "--set", "controller.horizon=0.01"], ["controller.horizon", "0.01", "shorter than the sample period"]),
    (["--controller", "nmpc", "--set", "controller.weight_bit=0"], ["controller.weight_bit", "0", "> 0"]),
    (["--controller", "nmpc", "--set", "controller.weight_rate=-1"], ["controller.weight_rate", "-1", "> 0"]),
    (["--controller", "nmpc", "--set", "controller.weight_floor=-2"], ["controller.weight_floor", "-2", ">= 0"]),
    (["--controller", "nmpc", "--set", "controller.torque_min=5000", "--set", "controller.torque_max=1000"],
     ["controller.torque_min", "5000", "controller.torque_max", "infeasible"]),
    (["--controller", "nmpc", "--set", "controller.solver=snopt"], ["controller.solver", "snopt", "ipopt"]),
    (["--controller", "nmpc", "--set", "controller.scheme=sqp-rti"], ["controller.scheme", "sqp-rti", "converged, rti"]),
    (["--controller", "nmpc", "--set", "controller.qp_solver=gurobi"], ["controller.qp_solver", "gurobi", "daqp"]),
    (["--controller", "nmpc", "--set", "controller.rti_iterations=0"], ["controller.rti_iterations", "0", "integer >= 1"]),
    (["--controller", "nmpc", "--set", "controller.scheme=converged", "--set", "controller.nlp_tolerance=0"],
     ["controller.nlp_tolerance", "0", "> 0"]),
    (["--controller", "nmpc", "--set", "controller.scheme=converged", "--set", "controller.ipopt_mu_init=-0.1"],
     ["controller.ipopt_mu_init", "-0.1", "> 0"]),
    (["--controller", "nmpc", "--set", "controller.rti_globalization=line-search"],
     ["controller.rti_globalization", "line-search", "none, trust-region"]),
    (["--controller", "nmpc", "--set", "controller.rti_start=cold"], ["controller.rti_start", "cold", "shifted, held"]),
    (["--controller", "nmpc", "--set", "controller.rti_tolerance=-1"], ["controller.rti_tolerance", "-1"]),
    (["--controller", "nmpc", "--set", "controller.estimator=ukf"], ["controller.estimator", "ukf", "ekf"]),
    (["--controller", "nmpc", "--set", "controller.fallback=open-loop"], ["controller.fallback", "open-loop"]),
    (["--controller", "nmpc", "--set", "controller.model=three-dof"], ["controller.model", "three-dof", "two-dof"]),
    (["--controller", "nmpc", "--set", "controller.weights=1"], ["controller.weights", "valid", "weight_bit"]),
    # A setting of the scheme not run would do nothing: refused, naming the scheme that reads it.
    (["--controller", "nmpc", "--set", "controller.solver=sqp"],
     ["controller.solver = 'sqp'", "scheme converged", "controller.scheme = rti (the default)"]),
    (["--controller", "nmpc", "--set", "controller.scheme=converged", "--set", "controller.rti_start=held",
      "--set", "controller.qp_solver=osqp"],
     ["controller.qp_solver = 'osqp'", "controller.scheme = converged does", "no controller.qp_solver and no "
      "controller.rti_start"]),
]


def _run(args, tmp_path):
    base = {"--plant": "two-dof", "--scenario": "phase2-stick-slip"}
    argv = ["simulate"]
    for flag, value in base.items():
        if flag not in args:
            argv += [flag, value]
    return main(argv + args + ["--out", str(tmp_path), "--no-plots"])


@pytest.mark.parametrize("args, words", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_input_gives_one_line_and_status_2(args, words, tmp_path, capsys):
    status = _run(args, tmp_path)
    err = capsys.readouterr().err
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert "Traceback" not in err
    assert not any(tmp_path.iterdir())  # nothing half-written


@pytest.mark.parametrize("solver, lacking, words", [
    ("ipopt", {"ipopt"}, ["controller.solver", "'ipopt'", "lacks the ipopt plug-in", "available here: sqp"]),
    ("sqp", {"qrqp"}, ["controller.solver", "'sqp'", "lacks the qrqp plug-in", "available here: ipopt"]),
])
def test_a_solver_whose_casadi_plugin_is_missing_gives_one_line_and_status_2(solver, lacking, words, tmp_path,
                                                                           capsys, monkeypatch):
    """As on a CasADi build without that plug-in (this one has them all): the lookups say it is absent."""
    import casadi

    has_nlpsol, has_conic = casadi.has_nlpsol, casadi.has_conic
    monkeypatch.setattr(casadi, "has_nlpsol", lambda name: name not in lacking and has_nlpsol(name))
    monkeypatch.setattr(casadi, "has_conic", lambda name: name not in lacking and has_conic(name))
    status = _run(["--controller", "nmpc", "--set", "controller.scheme=converged", "--set", f"controller.solver={solver}"],
                  tmp_path)
    lines = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(lines) == 1, lines
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert not any(tmp_path.iterdir())


def test_a_qp_solver_whose_casadi_plugin_is_missing_gives_one_line_and_status_2(tmp_path, capsys, monkeypatch):
    """The real-time iteration's QP solver, as on a CasADi build without daqp."""
    import casadi

    has_conic = casadi.has_conic
    monkeypatch.setattr(casadi, "has_conic", lambda name: name != "daqp" and has_conic(name))
    status = _run(["--controller", "nmpc", "--set", "controller.scheme=rti", "--set", "controller.qp_solver=daqp"],
                  tmp_path)
    lines = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(lines) == 1, lines
    for word in ["controller.qp_solver", "'daqp'", "lacks the daqp plug-in", "available here: qpoases"]:
        assert word in lines[0], (word, lines[0])
    assert not any(tmp_path.iterdir())


def test_command_line_exit_status_and_no_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "workbench", "simulate", "--plant", "two-dof", "--scenario", "phase2-stick-slip",
         "--set", "bit.radius=-1", "--out", str(tmp_path)],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "bit.radius" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "workbench", "simulate", "--bogus"], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0


def test_non_finite_state_stops_with_the_time():
    # A finite command of 1.7e308 V overflows the state (di/dt = V/L) in the first step.
    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant("two-dof", 2)
    with pytest.raises(SimulationError, match=r"non-finite at t = \d"):
        simulate(plant, scenario, controller=OpenLoop(1.7e308), duration=1.0)


class _FailsAtOneSecond:
    name, dt, commands_torque, torque_limit = "broken", 0.01, True, 60e3
    drive_dt, reads_truth, assumed_drive = 0.01, False, None

    def reset(self):
        pass

    def step(self, t, y, r):
        return (float("nan") if t >= 1.0 else 0.0), {"success": True}

    def config(self):
        return {"name": self.name}


def test_non_finite_controller_command_names_the_time_and_controller():
    scenario = get_scenario("phase2-smooth")
    with pytest.raises(SimulationError, match=r"controller 'broken' returned a non-finite command nan at t = 1 s"):
        simulate(plants.build_plant("two-dof", 2), scenario, controller=_FailsAtOneSecond(), duration=5.0)


def test_good_run_writes_the_files(tmp_path, capsys):
    status = main(["simulate", "--plant", "two-dof,multi-dof", "--scenario", "phase1-stick-slip", "--duration", "20",
                   "--set", "n_dof=20", "--set", "omega_rpm=40", "--out", str(tmp_path)])
    assert status == 0
    import json

    for name in ("two-dof", "multi-dof"):
        header = (tmp_path / name / "timeseries.csv").read_text().splitlines()[0].split(",")
        assert header[:8] == ["t", "omega_td", "omega_bit", "torque_td", "torque_surface", "torque_bit", "twist", "current"]
        assert {"voltage", "torque_friction"} <= set(header)
        data = json.loads((tmp_path / name / "metrics.json").read_text())
        assert set(data["metrics"]) == {"ssi", "stick_fraction", "omega_bit_peak_ratio", "period",
                                        "torque_surface_range", "tracking_rms", "settling_time", "energy_in",
                                        "tracking_rms_relative", "omega_td_oscillation", "torque_oscillation",
                                        "fatigue_damage_rate_max", "fatigue_critical_depth"}
        assert data["metrics"]["fatigue_damage_rate_max"] != data["metrics"]["fatigue_damage_rate_max"]  # NaN:
        # the paper's chains give no diameter, so no stress (docs/metrics.md)
        assert data["config"]["scenario"]["omega_d"] == pytest.approx(40 * 2 * np.pi / 60)
    assert json.loads((tmp_path / "multi-dof" / "metrics.json").read_text())["config"]["plant"]["n_disks"] == 20
    for png in ("torque_bit.png", "torque_friction.png", "speeds.png", "bit_speed_vs_twist.png"):
        assert (tmp_path / png).stat().st_size > 10_000


OUT_COMMANDS = {
    "simulate": ["simulate", "--plant", "two-dof", "--scenario", "phase2-smooth"],
    "study run": ["study", "run", "studies/fidelity.toml"],
    "export-nmpc": ["export-nmpc", "--plant", "two-dof", "--scenario", "phase2-smooth"],
    "tune": ["tune", "studies/robust_soft_speed.toml"],
    "reduce": ["reduce", "--plant", "multi-dof", "--order", "8"],
}


@pytest.mark.timeout(60)
@pytest.mark.parametrize("command", list(OUT_COMMANDS))
@pytest.mark.parametrize("where", ["a file", "under a file", "unwritable"])
def test_an_output_folder_that_cannot_be_written_is_refused_before_anything_runs(command, where, tmp_path, capsys):
    """``--out`` a file, a path under a file, or in /proc (where no one creates files): one line naming --out,
    the path and what is wrong, status 2, at parsing (before a simulation whose results could not be kept)."""
    blocker = tmp_path / "results.csv"
    blocker.write_text("kept\n")
    out, words = {"a file": (blocker, [str(blocker), "is a file", "expected a folder"]),
                  "under a file": (blocker / "run", [str(blocker / "run"), f"{blocker} is a file"]),
                  "unwritable": (Path("/proc/workbench-out"), ["/proc/workbench-out", "cannot create a file in /proc"]),
                  }[where]
    status = main(OUT_COMMANDS[command] + ["--out", str(out)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(lines) == 1, lines
    for word in ["--out", *words]:
        assert word in lines[0], (word, lines[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"] and blocker.read_text() == "kept\n"


@pytest.mark.timeout(120)
@pytest.mark.parametrize("script", ["paper_demo", "nmpc_fidelity", "nmpc_quality", "nmpc_minima"])
def test_the_study_scripts_check_their_output_folder_first(script, tmp_path):
    """The scripts behind `make demo` and the NMPC guide take the commands' --out check: status 2, argparse's
    usage and one error line naming the path, no traceback, nothing written (before: `nmpc_quality.py --out
    /proc/x` ended in a FileNotFoundError traceback)."""
    blocker = tmp_path / "results.csv"
    blocker.write_text("kept\n")
    proc = subprocess.run([sys.executable, f"studies/{script}.py", "--out", str(blocker / "run")], capture_output=True,
                          text=True, timeout=100, cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].endswith(
        f"error: argument --out: {blocker / 'run'}: {blocker} is a file; expected a folder, or a path to create one at")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"]


@pytest.mark.timeout(60)
def test_the_study_benchmark_refuses_a_study_it_cannot_load_before_it_runs_any(tmp_path):
    """`bench/bench_studies.py` with a study that does not load: status 2, one error line naming the file, no
    traceback, no table (before: a study given by its path, `studies/stick_slip_map.toml`, was looked for in
    `studies/studies/` and ended in a ConfigError traceback)."""
    missing = tmp_path / "missing.toml"
    root = Path(__file__).resolve().parents[1]
    for given in (str(missing), "nowhere/missing.toml"):  # a relative path is named as given, not under studies/
        proc = subprocess.run([sys.executable, str(root / "bench" / "bench_studies.py"), "stick_slip_map.toml", given],
                              capture_output=True, text=True, timeout=50, cwd=tmp_path)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
        assert proc.stderr.strip().splitlines()[-1] == f"bench_studies.py: error: {given}: no such study file"
        assert proc.stdout == ""  # refused before the first study ran
