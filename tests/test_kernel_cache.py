"""The simulator's results do not depend on whether its kernel was compiled in this process or loaded
from numba's on-disk cache (with LLVM's reassociation on they did: a study case's ssi moved in the 9th
digit between a fresh clone's first run and later ones)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

# 60 s of 2-DOF and 20-disk stick–slip, open loop and closed loop (the closed loop calls the kernel
# every 10 ms, so it also runs the per-call paths); prints a digest of every recorded output, bit for bit.
_RUN = """
import hashlib
import numpy as np
import plants
from controllers import build_controller
from workbench.sim.scenarios import get_scenario
from workbench.sim.loop import simulate
scenario = get_scenario("phase2-stick-slip")
digest = hashlib.sha256()
for name, over in (("two-dof", {}), ("multi-dof", {"n_dof": 20})):
    plant = plants.build_plant(name, scenario.phase, over)
    for controller in (None, build_controller("soft-speed", plant, scenario, {})):
        result = simulate(plant, scenario, controller, duration=60.0)
        for key in ("omega_bit", "omega_td", "torque_surface", "torque_friction"):
            digest.update(np.ascontiguousarray(result[key]).tobytes())
print(digest.hexdigest())
"""


@pytest.mark.slow
def test_fresh_compile_and_cached_kernel_give_identical_results(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    runs = [subprocess.run([sys.executable, "-c", _RUN], env=env, capture_output=True, text=True, check=True)
            for _ in range(2)]
    assert any((tmp_path / "numba-cache").rglob("*.nbi")), "the first run wrote no cache: nothing was compared"
    fresh, cached = (r.stdout.strip() for r in runs)
    assert len(fresh) == 64 and fresh == cached


@pytest.mark.timeout(300)
def test_the_kernel_compiles_once_whatever_the_spectrum_or_the_number_types():
    """An overdamped string (here the stuck one: a light top drive; every eigenvalue real, so numpy's eig
    returns real arrays) and a setting typed as
    an integer (TOML ``3``) run the kernel compiled for the default plant: before, each compiled it again
    (20–30 s on a cold cache, per process), and a TOML 3 and 3.0 gave runs 3e-17 apart."""
    import numpy as np

    import plants
    from controllers import build_controller
    from workbench.sim import kernel
    from workbench.sim.loop import simulate
    from workbench.sim.modal_engine import discretize
    from workbench.sim.scenarios import get_scenario

    scenario = get_scenario("phase2-stick-slip")

    def runs(over):
        plant = plants.build_plant("two-dof", scenario.phase, over)
        return [simulate(plant, scenario, controller, duration=2.0)
                for controller in (None, build_controller("pi", plant, scenario, {}))]

    runs({})
    compiled = (set(kernel.advance.signatures), set(kernel.advance_in.signatures))
    overdamped = {"top_drive.inertia": 1e-3}
    stuck = discretize(plants.build_plant("two-dof", scenario.phase, overdamped), 1e-3).pair.stick
    assert np.all(stuck.lam.imag == 0.0), "the stuck string is not overdamped: nothing is tested"
    runs(overdamped)
    as_integer = runs({"friction.velocity_threshold": 3, "top_drive.inductance": 1})
    assert (set(kernel.advance.signatures), set(kernel.advance_in.signatures)) == compiled
    as_float = runs({"friction.velocity_threshold": 3.0, "top_drive.inductance": 1.0})
    for a, b in zip(as_integer, as_float):
        assert np.array_equal(a["omega_bit"], b["omega_bit"]) and np.array_equal(a["torque_surface"], b["torque_surface"])
