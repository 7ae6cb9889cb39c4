"""Execute the tutorial notebooks before Sphinx reads them.

Each notebook of ``studies/notebooks`` (``tutorials_source``) is run by nbclient in that folder with
short runs (``WORKBENCH_NOTEBOOK_SHORT=1``) and written, with its outputs, to ``docs/tutorials/``
(not committed), which myst-nb then renders without executing again. A cell that raises fails the
build at once. A cell that produces nothing within ``tutorials_cell_timeout`` seconds is the
intermittent freeze of a kernel client on a widget cell (jupyter/nbclient#312: the kernel idle, the
client still waiting for its reply; seen here once, in the model-reduction notebook; a whole notebook
runs in 16–51 s here): that notebook is run again from a fresh kernel, at most ``tutorials_retries``
times, and every retry is printed, so a real hang still fails the build.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellTimeoutError
from sphinx.util import logging

logger = logging.getLogger(__name__)


def _execute(source: Path, timeout: float) -> nbformat.NotebookNode:
    book = nbformat.read(source, as_version=4)
    NotebookClient(book, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(source.parent)}}).execute()
    return book


def execute_tutorials(app) -> None:
    """Run every notebook of ``tutorials_source`` into the tutorials folder (see the module docstring)."""
    source = Path(app.confdir, app.config.tutorials_source).resolve()
    target = Path(app.confdir, "tutorials")
    os.environ["WORKBENCH_NOTEBOOK_SHORT"] = "1"  # the kernels inherit it
    os.environ.pop("MPLBACKEND", None)  # the kernels draw inline; a non-interactive backend draws nothing
    # The notebooks given no study write their results to a new temporary folder: here one of the
    # build's own, removed when the tutorials have run (this process keeps the temporary folder it had).
    with tempfile.TemporaryDirectory(prefix="tutorials_") as scratch:
        machine_tmp = os.environ.get("TMPDIR")
        os.environ["TMPDIR"] = scratch
        try:
            _execute_all(app, source, target)
        finally:
            if machine_tmp is None:
                os.environ.pop("TMPDIR")
            else:
                os.environ["TMPDIR"] = machine_tmp


def _execute_all(app, source: Path, target: Path) -> None:
    for notebook in sorted(source.glob("*.ipynb")):
        for attempt in range(app.config.tutorials_retries + 1):
            start = time.monotonic()
            try:
                book = _execute(notebook, app.config.tutorials_cell_timeout)
                break
            except CellTimeoutError:
                if attempt == app.config.tutorials_retries:
                    raise
                logger.info("tutorial %s: a cell gave no reply within %g s (kernel client freeze, "
                            "jupyter/nbclient#312); running it again (retry %d of %d)", notebook.name,
                            app.config.tutorials_cell_timeout, attempt + 1, app.config.tutorials_retries)
        nbformat.write(book, target / notebook.name)
        logger.info("tutorial %s executed in %.1f s", notebook.name, time.monotonic() - start)


def setup(app):
    app.add_config_value("tutorials_source", "../studies/notebooks", "env")
    app.add_config_value("tutorials_cell_timeout", 120.0, "env")
    app.add_config_value("tutorials_retries", 2, "env")
    app.connect("builder-inited", execute_tutorials)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
