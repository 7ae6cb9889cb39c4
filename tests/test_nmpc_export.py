"""The NMPC exported as C (controllers/rti_codegen.py, controllers/nmpc_export.py): the generated iteration
against the numba kernels, the compiled controller against the Python one in closed loop, the export compiled
by `make` alone into a library that needs only libc and libm, and bad input in one line.

The values these tests' docstrings give as measured are, where a test does not set
``controller.friction_smoothing``, the NMPC's with its friction surrogate 0.1 rad/s wide (its default until
2026-12-25); every assertion was checked again at the default since then, 0.5 rad/s."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import plants
from controllers.nmpc_export import compiler
from controllers.nmpc_setup import build_nmpc
from controllers.rti import RealTimeIteration
from controllers.rti_codegen import iteration_function
from plants.rom import reduce_plant
from plants.validation import ConfigError
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario, with_reference_speed


def _setup(name="two-dof", scenario="phase2-stick-slip"):
    scenario = get_scenario(scenario)
    plant = plants.build_plant(name, scenario.phase)
    return plant, with_reference_speed(plant, scenario)


@pytest.mark.timeout(120)
def test_the_generated_iteration_is_the_kernels_iteration():
    """One iteration from assorted states and guesses: the CasADi Function the C is generated from gives the
    numba kernels' QP solution within 1e-13 of its scale (measured: 4e-15–8e-15)."""
    plant, scenario = _setup()
    rti = build_nmpc(plant, scenario, {}).rti
    function = iteration_function(rti)
    rng = np.random.default_rng(3)
    rows = len(rti.lam_a)
    for torque in (0.0, 8000.0, 20000.0):
        x = rng.normal(size=rti.model.nx)
        guess = torque + 2000.0 * rng.normal(size=rti.n)
        rti.z0[:], rti.lam_x0[:], rti.lam_a0[:] = 0.0, 0.0, 0.0
        plan, change, ok, _, bad = rti._iteration(x, scenario.omega_d, torque, 0.0, guess)
        out = function(x, scenario.omega_d, torque, 0.0, guess, np.zeros(rti.n), np.zeros(rti.n), np.zeros(rows),
                       math.inf)
        z = np.asarray(out[0]).ravel()
        assert ok and bool(float(out[5])) and bad == int(float(out[6])) == 0
        assert np.max(np.abs(z - rti.z)) <= 1e-13 * max(1.0, np.max(np.abs(rti.z)))
        assert float(out[4]) == pytest.approx(change, rel=1e-12, abs=1e-9)


@pytest.mark.timeout(120)
def test_the_generated_iteration_softens_the_voltage_limit_where_the_kernels_do():
    """The top drive at the steady speed that needs 110 % of the voltage limit: the hard QP is infeasible, and
    the generated iteration's softened branch gives the kernels' softened QP solution, moves within 1e-11 of
    their scale (measured 4.5e-13) and multipliers within 1e-10 (measured 1.1e-13)."""
    from scipy.optimize import brentq

    plant, scenario = _setup()
    rti = build_nmpc(plant, scenario, {}).rti
    m = rti.model
    row, feed = m.voltage
    limit = rti.limits[3]
    w = brentq(lambda v: float(row @ m.steady_state(v)[0] + feed * m.steady_state(v)[1]) - 1.1 * limit, 1.0, 300.0)
    x, u = m.steady_state(w)
    guess = np.full(rti.n, u)
    rti.z0[:], rti.lam_x0[:], rti.lam_a0[:] = 0.0, 0.0, 0.0
    _, _, ok, status, _ = rti._iteration(x, 0.3 * w, u, 0.0, guess)
    assert ok and status.startswith("voltage limit softened")
    out = iteration_function(rti)(x, 0.3 * w, u, 0.0, guess, np.zeros(rti.n), np.zeros(rti.n),
                                  np.zeros(len(rti.lam_a)), math.inf)
    assert bool(float(out[5]))
    assert np.max(np.abs(np.asarray(out[0]).ravel() - rti.z)) <= 1e-11 * max(1.0, np.max(np.abs(rti.z)))
    assert np.max(np.abs(np.asarray(out[2]).ravel() - rti.lam_a)) <= 1e-10


@pytest.mark.timeout(300)
@pytest.mark.parametrize("estimator", ["true", "ekf"])
@pytest.mark.parametrize("name", ["two-dof", "rom"])
def test_the_compiled_controller_gives_the_python_torque_sequence(name, estimator, tmp_path, monkeypatch):
    """20 s of phase-2 stick–slip from the stuck bit, the NMPC on its own model (the true state: for the 2-DOF
    solved from the outputs, for the ROM 16 the model driven by the measured friction; or the EKF on the
    measured speed, torque and current), every sample through the compiled library: the drive torque equals
    the Python backend's within 1e-12 relative (measured 1.4e-14 and 2.3e-14 with the true state, 1.7e-13 and
    2.0e-13 with the EKF, whose gain solves a 3 × 3 system by QR where numpy uses LU) and no sample fails."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))  # compiled here, not in the user's cache
    if name == "rom":
        plant = reduce_plant(plants.build_plant("multi-dof", 2), order=16, channels="torque")
        scenario = with_reference_speed(plant, get_scenario("phase2-stick-slip"))
    else:
        plant, scenario = _setup()
    runs = {b: simulate(plant, scenario, build_nmpc(plant, scenario, {"backend": b, "estimator": estimator}),
                        duration=20.0)
            for b in ("python", "c")}
    python, c = runs["python"], runs["c"]
    scale = np.max(np.abs(python["torque_td"]))
    assert np.max(np.abs(c["torque_td"] - python["torque_td"])) <= 1e-12 * scale
    assert np.all(np.asarray(c.log["success"], dtype=bool)) and set(c.log["source"]) == {"nmpc"}
    assert np.array_equal(c.log["iterations"], python.log["iterations"])
    assert np.max(np.abs(np.asarray(c.log["omega_bit_est"]) - python.log["omega_bit_est"])) <= 1e-9


@pytest.mark.timeout(300)
@pytest.mark.parametrize("globalization, start", [("none", "shifted"), ("trust-region", "shifted"), ("none", "held"),
                                                  ("trust-region", "held")])
def test_the_compiled_controller_softens_and_judges_steps_as_the_python_one(globalization, start, tmp_path,
                                                                            monkeypatch):
    """10 s of the 2-DOF predicting the 200-DOF in phase-2 stick–slip from the stuck bit. Its hard QP fails in
    two samples of the start-up (6 and 7: the voltage limit cannot be met, measured), so the QP with the voltage
    limit softened is solved there. The compiled library and the exported iteration in CasADi's virtual machine
    give the Python backend's drive torque within 1e-10 relative, the same iterations, and no failed sample.
    Measured on one BLAS thread (the suite's, tests/conftest.py; AMD EPYC, 2026-12-25), VM and C: 5.3e-12 and
    9.9e-13 (shifted start), 5.3e-12 and 9.8e-13 with the trust region, 1.4e-11 and 6.0e-12 (held start), 1.1e-12
    and 2.2e-12 with both; the difference grows to ~1e-9 by 20 s, where this closed loop's stick–slip amplifies
    round-off, so the bound is 7× the largest measured, and a wrong start in the C gave 4.8e-2. Before the
    generated code was freed of CasADi's early return on a failed QP, the C failed the samples the softened QP
    serves. With the trust region the held start rejects steps at sample 7, and at the softened samples how many
    steps are rejected turns on the last digits, so the count of trials may differ there, the torque the same
    within the bound (restored: the plan kept is the last accepted one). Measured: with the held start Python
    restores a rejected step five times at sample 7 (once on two BLAS threads), the VM takes three trials fewer
    there (998 in 10 s against 1001), the C as many; with the shifted start Python rejects none (four on two
    BLAS threads) and the C takes one trial more at sample 7 (699 against 698). All with the friction surrogate
    0.1 rad/s wide (the default before 2026-12-25), kept here: at the default 0.5 rad/s the trust region rejects
    no step in this run (measured), and the path that restores a rejected plan would go unexercised."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    samples, rejected = [0], []  # the samples the Python iteration stepped; those where it rejected a step
    step, restore = RealTimeIteration.step, RealTimeIteration._restore
    monkeypatch.setattr(RealTimeIteration, "step",
                        lambda self, *args: (samples.__setitem__(0, samples[0] + 1), step(self, *args))[1])
    monkeypatch.setattr(RealTimeIteration, "_restore", lambda self: (rejected.append(samples[0] - 1), restore(self)))
    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant("multi-dof", scenario.phase)
    scenario = with_reference_speed(plant, scenario)
    settings = {"model": "two-dof", "scheme": "rti", "rti_globalization": globalization, "rti_start": start,
                "friction_smoothing": 0.1}
    runs = {}
    for backend in ("python", "casadi", "c"):
        runs[backend] = simulate(plant, scenario, build_nmpc(plant, scenario, dict(settings, backend=backend)),
                                 duration=10.0)
        if backend == "python":
            assert (len(rejected) > 0) == ((globalization, start) == ("trust-region", "held"))
            assert samples[0] == len(runs["python"].log["iterations"])
            judged = set(rejected)  # (the VM backend steps through the same class)
    python = runs["python"]
    softened = {i for i, s in enumerate(python.log["status"]) if "voltage limit softened" in str(s)}
    assert softened == {6, 7}
    judged = judged | softened if globalization == "trust-region" else set()
    scale = np.max(np.abs(python["torque_td"]))
    for backend in ("casadi", "c"):
        assert np.max(np.abs(runs[backend]["torque_td"] - python["torque_td"])) <= 1e-10 * scale
        assert np.all(np.asarray(runs[backend].log["success"], dtype=bool))
        theirs, ours = np.asarray(runs[backend].log["iterations"]), np.asarray(python.log["iterations"])
        apart = np.flatnonzero(theirs != ours)
        assert set(apart.tolist()) <= judged, (backend, apart, judged)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("globalization", ["none", "trust-region"])
def test_the_export_builds_with_make_into_a_library_of_libc_and_libm(globalization, tmp_path):
    """`workbench export-nmpc`, then `make` and `make example` in the folder, nothing else: the library links
    only libc and libm, and the example program starts the NMPC from a stuck bit at the torque-rate limit. The
    hand-written sources (``nmpc.c``, ``example.c``; not CasADi's generated code) compile without a warning
    under ``-Wall -Wextra``, with either globalisation."""
    out = tmp_path / "export"
    proc = subprocess.run([sys.executable, "-m", "workbench", "export-nmpc", "--plant", "two-dof", "--scenario",
                           "phase2-stick-slip", "--set", f"controller.rti_globalization={globalization}",
                           "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for target in ([], ["example"]):
        built = subprocess.run(["make", "-s", *target], cwd=out, capture_output=True, text=True, timeout=240)
        assert built.returncode == 0, built.stderr
    strict = subprocess.run([compiler(), "-Wall", "-Wextra", "-Werror", "-fsyntax-only", "-Iinclude", "nmpc.c",
                             "example.c"], cwd=out, capture_output=True, text=True, timeout=60)
    assert strict.returncode == 0, strict.stderr
    libraries = subprocess.run(["ldd", str(out / "libnmpc.so")], capture_output=True, text=True).stdout
    linked = {line.split()[0] for line in libraries.splitlines() if "=>" in line}
    assert linked <= {"libc.so.6", "libm.so.6"}, linked
    lines = subprocess.run([str(out / "example")], capture_output=True, text=True, timeout=60).stdout.splitlines()
    commands = [float(line.split()[1]) for line in lines]
    rate = 2e5 * 0.05  # the drive's torque-rate limit [N·m/s] times the sample period [s]
    assert len(commands) == 20 and commands[0] == pytest.approx(rate, rel=1e-12)
    assert np.all(np.diff(commands[:4]) == pytest.approx(rate, rel=1e-9))


BAD = [
    ({"backend": "fpga"}, "controller.backend = 'fpga': unknown; expected one of python, casadi, c"),
    ({"backend": "c", "qp_solver": "osqp"}, "controller.backend = c: controller.qp_solver = 'osqp': the export builds on daqp"),
    ({"backend": "c", "scheme": "converged"}, "controller.backend = c: controller.scheme = 'converged'"),
    ({"backend": "c", "deadline": 0.01}, "controller.backend = c: controller.deadline"),
]


@pytest.mark.timeout(60)
@pytest.mark.parametrize("settings, message", BAD)
def test_a_backend_that_cannot_run_is_refused(settings, message):
    plant, scenario = _setup()
    with pytest.raises(ConfigError) as error:
        build_nmpc(plant, scenario, settings)
    assert message in str(error.value)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("backend, message", [
    ("c", "controller.backend = c: no C compiler 'no-such-compiler' on PATH"),
    ("fpga", "controller.backend = 'fpga': unknown; expected one of python, casadi, c"),
])
def test_a_bad_backend_on_the_command_line_is_one_line(tmp_path, backend, message):
    proc = subprocess.run([sys.executable, "-m", "workbench", "simulate", "--plant", "two-dof", "--scenario",
                           "phase2-stick-slip", "--controller", "nmpc", "--set", f"controller.backend={backend}",
                           "--duration", "1", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "CC": "no-such-compiler"})
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert message in lines[0]


@pytest.mark.timeout(300)
def test_the_compiled_ekf_refuses_a_late_mwd_sample_and_takes_one_on_time(tmp_path, monkeypatch):
    """The exported EKF fuses an MWD sample at the sample it arrives at; the Python EKF fuses a late one at its own
    sample. A late one under ``backend = c`` is refused in one line at its arrival (the sample at 1.5 s of one
    taken at 0.5 s); one on time runs, with the Python backend's drive torque (measured 2.0e-13
    relative over 5 s; bound 1e-12, as the EKF test above)."""
    from workbench.sim.measurements import MeasurementSpec

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    plant, scenario = _setup()
    settings = {"backend": "c", "estimator": "ekf"}
    with pytest.raises(ConfigError, match=r"^controller.backend = c: the exported EKF fuses an MWD sample at the "
                                          r"sample it arrives at, and this one was taken 1 s before"):
        simulate(plant, scenario, build_nmpc(plant, scenario, settings), duration=5.0,
                 measurement=MeasurementSpec(mwd_period=0.5, mwd_delay=1.0))
    on_time = MeasurementSpec(mwd_period=0.5)
    runs = {b: simulate(plant, scenario, build_nmpc(plant, scenario, {**settings, "backend": b}), duration=5.0,
                        measurement=on_time)["torque_td"] for b in ("python", "c")}
    assert np.max(np.abs(runs["c"] - runs["python"])) <= 1e-12 * np.max(np.abs(runs["python"]))
