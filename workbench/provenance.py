"""What produced a result: the workbench's version, a fingerprint of its code and the numerical stack.

Every ``metrics.json`` (simulation and study case) and every study report records these,
so a result can be reproduced, and a study rerun after a change of code recomputes the
cases an older code produced (:mod:`workbench.study.runner`).

The code fingerprint is the SHA-256 of the package's source files (``plants``,
``controllers``, ``workbench``: every ``.py``, by relative path and content) and of the
compiled kernel's iteration limits; the numerical stack is
recorded apart, by version.
"""

from __future__ import annotations

import hashlib
import platform
from functools import lru_cache
from importlib import metadata
from pathlib import Path

__all__ = ["code_fingerprint", "stack_versions", "provenance", "workbench_version", "STACK"]

_PACKAGES = ("plants", "controllers", "workbench")
#: Distributions whose versions can change a result's digits.
STACK = ("numpy", "scipy", "numba", "llvmlite", "casadi", "control", "slycot", "threadpoolctl")


@lru_cache(maxsize=1)
def workbench_version() -> str:
    """The installed package's version (``workbench --version``, and every ``metrics.json``)."""
    try:
        return metadata.version("stickslip-workbench")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 (first 16 hex digits) of the packages' source and the kernel's limits."""
    from workbench.sim import kernel

    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for package in _PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(b"\0")
            digest.update(path.read_bytes())
            digest.update(b"\0")
    digest.update(repr((kernel.LIMITS, kernel._QUICK_SPAN)).encode())
    return digest.hexdigest()[:16]


@lru_cache(maxsize=1)
def stack_versions() -> dict:
    """{distribution: version} of the numerical stack, and Python's."""
    versions = {"python": platform.python_version()}
    for name in STACK:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def provenance() -> dict:
    """The keys every result file carries: workbench version, code fingerprint, versions."""
    return {"workbench_version": workbench_version(), "code_fingerprint": code_fingerprint(),
            "versions": stack_versions()}
