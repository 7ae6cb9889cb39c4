"""Sphinx configuration of the workbench's documentation (``make docs`` builds it into ``docs/_build``).

Sphinx with MyST (the pages are Markdown, as the README was) and myst-nb, which renders the
tutorial notebooks. The tutorials extension (``_ext/tutorials.py``) executes
the notebooks first. The build runs with warnings as errors (``-W``) and nitpicky
references: a docstring that names a workbench object which does not exist fails it. References
into other projects (numpy, control, casadi, ...) are not checked, since the build is offline.
"""

from __future__ import annotations

import inspect
import re
import sys
from pathlib import Path

import jupyter_server_mathjax
from sphinx.util import logging

logger = logging.getLogger(__name__)

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))

project = "Stick–slip workbench"
author = "the stick–slip workbench developers"
copyright = "2026, " + author  # noqa: A001 - Sphinx's name

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "cli_reference",
    "tutorials",
]

exclude_patterns = ["_build", "**.ipynb_checkpoints"]
html_theme = "furo"
html_title = project
# MathJax from the jupyter-server-mathjax wheel, copied into the site: the pages render their
# equations without a network (the build and its readers may be offline).
html_static_path = [str(Path(jupyter_server_mathjax.__file__).parent / "static")]
mathjax_path = "MathJax.js?config=TeX-AMS-MML_HTMLorMML-full"
# MathJax 2 as that wheel ships it: the HTML-CSS output with its only font, STIX-Web (the TeX fonts
# MathJax would look for first are not in the wheel).
mathjax2_config = {
    "tex2jax": {"inlineMath": [["\\(", "\\)"]], "displayMath": [["\\[", "\\]"]]},
    "HTML-CSS": {"availableFonts": ["STIX-Web"], "preferredFont": "STIX-Web", "webFont": "STIX-Web", "imageFont": None},
}
myst_update_mathjax = False  # keep Sphinx's MathJax 2 configuration (myst would write MathJax 3's)

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# The tutorials: executed at every build by the `tutorials` extension (short runs, as `make test` runs
# them; a failing cell fails the build), then rendered by myst-nb with their outputs.
nb_execution_mode = "off"

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
nitpicky = True
# Not checkable offline (no intersphinx): names from Python, numpy, scipy, control, casadi, pandas,
# matplotlib, dask, numba, and typing constructs as autodoc renders them.
nitpick_ignore_regex = [
    ("py:.*", r"(numpy|np|scipy|control|ct|casadi|ca|pandas|pd|matplotlib|dask|distributed|numba|"
              r"collections|typing|pathlib|os|argparse|enum|dataclasses|concurrent)(\..*)?"),
    ("py:.*", r"(int|float|str|bool|dict|list|tuple|set|frozenset|bytes|object|type|None|callable|"
              r"Callable|Iterable|Iterator|Sequence|Mapping|Any|Path|ndarray|NDArray|StateSpace|"
              r"TransferFunction|Figure|Axes|DataFrame|Series|Protocol|Enum|Number|optional|"
              r"array_like|array|function|Literal|ClassVar|Self)"),
]


_LITERAL = re.compile(r"(``.*?``|`[^`]*`)")


def _absolute_value_bars(app, what, name, obj, options, lines):
    """Docstrings write |x| for an absolute value; outside literals escape the bars, which
    reStructuredText would otherwise read as substitution references."""
    for i, line in enumerate(lines):
        parts = _LITERAL.split(line)
        lines[i] = "".join(part if j % 2 else part.replace("|", "\\|") for j, part in enumerate(parts))


def _exported_needs_docs(app, what, name, obj, skip, options):
    """An object a module exports in ``__all__`` that autodoc would skip for want of a docstring (or a
    ``#:`` comment, for data) is a warning, hence an error of the build: the API reference is
    complete or the build fails."""
    module = sys.modules.get(getattr(app.env, "temp_data", {}).get("autodoc:module") or "")
    if skip and what == "module" and module is not None and name in getattr(module, "__all__", ()):
        logger.warning("%s.%s is exported (__all__) but has no documentation", module.__name__, name)
    elif skip and what == "class" and not name.startswith("_") and callable(obj) and not inspect.getdoc(obj):
        logger.warning("the public method %s has no documentation", getattr(obj, "__qualname__", name))
    return None


def setup(app):
    app.connect("autodoc-process-docstring", _absolute_value_bars)
    app.connect("autodoc-skip-member", _exported_needs_docs)
