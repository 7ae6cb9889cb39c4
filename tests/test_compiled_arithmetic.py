"""Compiled code does IEEE arithmetic wherever it was compiled: every numba function of the project states
``fastmath=False``. A function that states no flags inherits those of the first caller compiled with it and
numba's cache keeps them, and fused multiply-adds or reassociation make LLVM's code, so the results, depend on
which process compiled what first (workbench.sim.kernel's note: one case of `make demo` gave ssi 0.0845 on a
fresh clone and 0.0835 after a recompile of the same source). The test reads the sources, so a new kernel
without the flag, or with fast math, fails here rather than in a study that does not reproduce."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("plants", "controllers", "workbench")
COMPILERS = {"njit", "jit"}


def _compiler_calls(tree: ast.AST):
    """(line, the call or bare name) of every numba njit/jit use: as a decorator, bare or called, or called
    on a function."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for decorator in node.decorator_list:
                if isinstance(decorator, ast.Name) and decorator.id in COMPILERS:
                    yield decorator.lineno, None  # bare @njit: no flags (a called one is a Call, below)
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in COMPILERS:
            yield node.lineno, node


@pytest.mark.timeout(60)
def test_every_compiled_function_states_ieee_arithmetic():
    found, wrong = 0, []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            for line, call in _compiler_calls(ast.parse(path.read_text(), str(path))):
                found += 1
                flags = {} if call is None else {k.arg: k.value for k in call.keywords}
                value = flags.get("fastmath")
                if not (isinstance(value, ast.Constant) and value.value is False):
                    wrong.append(f"{path.relative_to(ROOT)}:{line}: fastmath = "
                                 f"{'not stated' if value is None else ast.unparse(value)}")
    assert found >= 45, found  # the kernels' 50 (2026-12-24): the scan sees them
    assert not wrong, "\n".join(wrong)
