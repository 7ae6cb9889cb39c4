"""The layers run one way — plants ← controllers ← workbench — and roles are declared, not probed.

Read from the source (every import statement, at module level or inside a function), so a
backward import added anywhere fails here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: What each layer may not import.
FORBIDDEN = {"plants": ("controllers", "workbench"), "controllers": ("workbench",)}
#: Modules where a controller's or plant's role must be read from a declared attribute.
NO_PROBING = ("workbench/sim/loop.py", "workbench/sim/engine.py", "workbench/sim/modal_engine.py",
              "workbench/analysis/stability.py", "controllers/nmpc_setup.py", "plants/modes.py",
              "workbench/analysis/linear.py")


def _imports(path: Path) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
    return found


@pytest.mark.timeout(30)
@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_a_layer_imports_nothing_above_it(layer):
    files = sorted((ROOT / layer).rglob("*.py"))
    assert files, f"no modules found in {layer}/"
    wrong = [f"{path.relative_to(ROOT)}:{line} imports {name}"
             for path in files for line, name in _imports(path)
             if name.split(".")[0] in FORBIDDEN[layer]]
    assert not wrong, "\n".join(wrong)


@pytest.mark.timeout(30)
@pytest.mark.parametrize("module", NO_PROBING)
def test_no_attribute_probing_of_roles(module):
    tree = ast.parse((ROOT / module).read_text())
    probes = [f"{module}:{node.lineno} {node.func.id}(...)" for node in ast.walk(tree)
              if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id in ("hasattr", "getattr")]
    assert not probes, "\n".join(probes)


@pytest.mark.timeout(30)
def test_the_checker_sees_a_backward_import(tmp_path):
    """The import reader finds imports inside functions too (as the old controllers/industrial.py had)."""
    sample = tmp_path / "sample.py"
    sample.write_text("import math\n\ndef f():\n    from workbench.analysis.linear import linear_report\n")
    assert (4, "workbench.analysis.linear") in _imports(sample)
