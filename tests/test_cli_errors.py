"""The command line never shows a traceback unless asked (issue 12, item 5), documents every
option, and starts without the heavy numerical imports (item 10)."""

import argparse
import subprocess
import sys

import pytest

from workbench import cli

pytestmark = pytest.mark.timeout(60)


def test_an_unexpected_exception_is_one_line_and_status_1(monkeypatch, capsys):
    import workbench.runs

    def broken(*args, **kwargs):
        raise KeyError("omega_x")

    monkeypatch.setattr(workbench.runs, "simulate_and_write", broken)
    argv = ["simulate", "--plant", "two-dof", "--scenario", "phase2-smooth", "--out", "unused"]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("workbench: internal error in simulate: KeyError: 'omega_x' (rerun with --debug")
    with pytest.raises(KeyError):  # --debug: the traceback, before or after the command
        cli.main(["--debug", *argv])
    with pytest.raises(KeyError):
        cli.main([*argv, "--debug"])


def test_version_and_help_on_every_option(capsys):
    from importlib.metadata import version

    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"workbench {version('stickslip-workbench')}"
    parsers = [cli._parser()]
    missing = []
    while parsers:
        parser = parsers.pop()
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                parsers += list(action.choices.values())
            elif not action.help:
                missing.append(f"{parser.prog} {'/'.join(action.option_strings) or action.dest}")
    assert not missing, missing


def test_controller_choices_are_listed(capsys):
    assert cli.main(["simulate", "--help"]) == 0
    assert "oneof:open-loop,pi,soft-speed,soft-torque,z-torque,nmpc" in "".join(capsys.readouterr().out.split())


def test_help_does_not_import_the_numerical_stack():
    """`workbench --help` and `list` answer fast because python-control, scipy.signal, numba and CasADi
    are imported only by the commands that use them (0.12 s for --help measured, against 1.3 s)."""
    code = ("import sys, workbench.cli; workbench.cli.main(['list']); "
            "print(sorted(m for m in ('control', 'scipy.signal', 'numba', 'casadi', 'matplotlib.pyplot') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=50, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_a_closed_output_pipe_is_not_an_internal_error(tmp_path):
    """`workbench simulate … | head -0`: the reader has gone; exit 141 (as SIGPIPE) and nothing on stderr."""
    argv = [sys.executable, "-m", "workbench", "simulate", "--plant", "two-dof", "--scenario", "phase2-smooth",
            "--duration", "40", "--out", str(tmp_path), "--no-plots"]
    run = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    run.stdout.close()
    err = run.stderr.read().decode()
    assert run.wait(timeout=50) == 141 and err == "", err
