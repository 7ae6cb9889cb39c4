"""The install is the tested one (issue 12, items 8 and 9): every test has a time limit, the
Jupyter kernel is one that does not freeze, and the numerical stack is the version pinned in
requirements.lock (which `make` installs from)."""

from importlib.metadata import version
from pathlib import Path

import pytest

from workbench.provenance import STACK

LOCK = Path(__file__).resolve().parents[1] / "requirements.lock"


def _pins() -> dict:
    pins = {}
    for line in LOCK.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, pinned = line.partition("==")
            pins[name.strip().lower().replace("_", "-")] = pinned.strip()
    return pins


def test_every_test_has_a_time_limit(request):
    """pytest-timeout is configured for the whole suite (a hang fails the test that hangs)."""
    assert float(request.config.getini("timeout")) > 0
    assert request.config.pluginmanager.hasplugin("timeout")


def test_jupyter_kernel_is_below_7():
    """ipykernel 7 freezes executions intermittently (ipython/ipykernel#1471): a notebook test stalled ten minutes."""
    assert int(version("ipykernel").split(".")[0]) < 7


@pytest.mark.parametrize("name", [*STACK, "ipykernel", "nbclient", "pytest-timeout", "hypothesis"])
def test_installed_versions_are_the_locked_ones(name):
    """Bit-for-bit results depend on numba, llvmlite, the BLAS and CasADi: they are pinned and installed as pinned."""
    pins = _pins()
    assert name in pins, f"{name} is not pinned in requirements.lock"
    assert version(name) == pins[name], (name, version(name), pins[name])
