"""The documentation's generated parts (issue 16): the API reference covers what every module exports,
every exported function and class (and its public methods) has a docstring, and the CLI reference is
what `workbench COMMAND --help` prints. `make docs` (in CI after `make test`) builds the site with
warnings as errors; these checks run without Sphinx."""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

from workbench.cli import HELP_WIDTH, command_help

ROOT = Path(__file__).resolve().parent.parent
API = ROOT / "docs" / "api"


def _modules():
    for package in ("plants", "controllers", "workbench"):
        top = importlib.import_module(package)
        yield top
        for info in pkgutil.walk_packages(top.__path__, package + "."):
            if not info.name.endswith("__main__"):
                yield importlib.import_module(info.name)


EXPORTING = [m for m in _modules() if hasattr(m, "__all__")]


def _api_pages() -> tuple[set[str], dict[str, set[str]], set[str]]:
    """(modules documented with all their members, module → explicitly listed members, autofunction targets)."""
    text = "\n".join(p.read_text() for p in sorted(API.glob("*.md")))
    whole, listed = set(), {}
    for name, members in re.findall(r"\.\. automodule:: (\S+)\n((?:   :\S+:.*\n)*)", text):
        explicit = re.search(r":members: (.+)", members)
        if explicit:
            listed[name] = {m.strip() for m in explicit.group(1).split(",")}
        elif ":members:" in members:
            whole.add(name)
    return whole, listed, set(re.findall(r"\.\. autofunction:: (\S+)", text))


def _home(module, name: str) -> str:
    obj = getattr(module, name)
    return getattr(obj, "__module__", module.__name__) if inspect.isclass(obj) or inspect.isfunction(obj) \
        else module.__name__


def test_the_api_reference_covers_every_export():
    whole, listed, functions = _api_pages()
    missing = []
    for module in EXPORTING:
        for name in module.__all__:
            home = _home(module, name)
            obj = getattr(module, name)
            covered = (home in whole or f"{home}.{name}" in functions
                       or any(name in names and getattr(importlib.import_module(m), name, None) is obj
                              for m, names in listed.items())
                       or any(name in getattr(importlib.import_module(m), "__all__", ())  # data re-exported
                              and getattr(importlib.import_module(m), name) is obj for m in whole))
            if not covered:
                missing.append(f"{module.__name__}.{name} (defined in {home})")
    assert not missing, "exported but not in docs/api: " + ", ".join(missing)


def _public_api():
    for module in EXPORTING:
        for name in module.__all__:
            obj = getattr(module, name)
            if (inspect.isclass(obj) or inspect.isfunction(obj)) and obj.__module__ == module.__name__:
                yield f"{module.__name__}.{name}", obj


def test_every_exported_function_class_and_public_method_has_a_docstring():
    bare = []
    for qualified, obj in _public_api():
        if not inspect.getdoc(obj):
            bare.append(qualified)
        if inspect.isclass(obj):
            for attr, value in vars(obj).items():
                member = getattr(obj, attr)
                if not attr.startswith("_") and (inspect.isfunction(value) or isinstance(value, (property, classmethod,
                                                                                                  staticmethod))):
                    if not inspect.getdoc(member):
                        bare.append(f"{qualified}.{attr}")
    assert not bare, "no docstring: " + ", ".join(bare)


def test_the_api_is_big_enough_for_the_check_to_mean_something():
    assert len(list(_public_api())) > 100  # 165 functions and classes when written


@pytest.mark.timeout(120)
def test_the_cli_reference_is_what_help_prints():
    texts = command_help()
    assert {"workbench", "workbench simulate", "workbench study run", "workbench reduce"} <= set(texts)
    env = {**os.environ, "COLUMNS": str(HELP_WIDTH)}
    for command, text in texts.items():
        args = [sys.executable, "-m", "workbench", *command.split()[1:], "--help"]
        shown = subprocess.run(args, capture_output=True, text=True, env=env, timeout=60, check=True).stdout
        assert shown == text, command
