"""One BLAS thread for reproducible runs, including the OpenBLAS that CasADi bundles.

Multithreaded BLAS may sum in a different order from run to run, and a closed
loop near a stick–slip boundary amplifies such last-digit differences (measured:
an NMPC case's ssi 0.083, 0.092 or 0.095 by BLAS threading), so study cases run
on one BLAS thread each and the parallelism is across cases; the command line
(:func:`workbench.cli.main`) and the test suite run on one too.

threadpoolctl finds numpy's, scipy's and slycot's OpenBLAS by their file names,
but not CasADi's (``libcasadi-tp-openblas``, which IPOPT's MUMPS calls), and it
limits only the libraries loaded when a limit is entered, whereas scipy.linalg,
slycot and CasADi's solver plug-ins load theirs on first use (a fresh worker's
first case would run them on every core, its later cases on one).
:func:`one_blas_thread` registers a controller for CasADi's OpenBLAS and loads
all four before limiting.
"""

from __future__ import annotations

from functools import lru_cache

import threadpoolctl

__all__ = ["one_blas_thread", "blas_threads"]


class _CasadiOpenBLAS(threadpoolctl.OpenBLASController):
    """threadpoolctl's OpenBLAS controller, for the copy CasADi ships under its own name."""

    internal_api = "openblas-casadi"
    filename_prefixes = ("libcasadi-tp-openblas",)


@lru_cache(maxsize=1)
def _prepare() -> threadpoolctl.ThreadpoolController:
    """Load the four BLAS copies and return a controller of them all (finding them scans the process's
    libraries, about 6 ms: done once)."""
    threadpoolctl.register(_CasadiOpenBLAS)
    import casadi
    import scipy.linalg  # noqa: F401 - loads scipy's OpenBLAS
    import slycot  # noqa: F401 - loads slycot's OpenBLAS (balanced truncation)

    casadi.load_nlpsol("ipopt")  # loads libcasadi-tp-openblas
    return threadpoolctl.ThreadpoolController()


def one_blas_thread():
    """A context manager (``with one_blas_thread(): ...``) running every BLAS of the process on one thread."""
    return _prepare().limit(limits=1)


def blas_threads() -> dict[str, int]:
    """Thread count of each BLAS loaded in this process, by library file name."""
    _prepare()
    return {info["filepath"].rsplit("/", 1)[-1]: info["num_threads"] for info in threadpoolctl.threadpool_info()
            if info["user_api"] == "blas"}
