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


def test_an_unexpected_error_of_several_lines_is_one_line_whole(monkeypatch, capsys):
    """A RuntimeError worded as CasADi words them: the location on the first line, the reason on the next. The
    line printed was the first alone, which says nothing of what went wrong."""
    import workbench.runs

    def broken(*args, **kwargs):
        raise RuntimeError("Error in Function::call for 'f' [MXFunction] at .../casadi/core/function.cpp:514:\n"
                           ".../casadi/core/function_internal.hpp:1794: Input 0 (i0) has mismatching shape.\n\n"
                           " - The input dimension N-by-M (here 2-by-1)")

    monkeypatch.setattr(workbench.runs, "simulate_and_write", broken)
    assert cli.main(["simulate", "--plant", "two-dof", "--scenario", "phase2-smooth", "--out", "unused"]) == 1
    assert capsys.readouterr().err == (
        "workbench: internal error in simulate: RuntimeError: Error in Function::call for 'f' [MXFunction] at "
        ".../casadi/core/function.cpp:514: .../casadi/core/function_internal.hpp:1794: Input 0 (i0) has mismatching "
        "shape. - The input dimension N-by-M (here 2-by-1) (rerun with --debug for the traceback)\n")


def test_an_interrupted_simulate_keeps_and_reports_the_plants_it_finished(monkeypatch, capsys, tmp_path):
    """Ctrl-C during the second plant: the first plant's files are on disk and its lines were printed."""
    import workbench.runs

    real, calls = workbench.runs.simulate, []

    def interrupted_on_the_second(plant, *args, **kwargs):
        calls.append(plant.name)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(plant, *args, **kwargs)

    monkeypatch.setattr(workbench.runs, "simulate", interrupted_on_the_second)
    argv = ["simulate", "--plant", "two-dof", "--plant", "multi-dof", "--scenario", "phase2-smooth",
            "--duration", "2", "--no-plots", "--out", str(tmp_path)]
    assert cli.main(argv) == 130
    captured = capsys.readouterr()
    assert calls == ["two-dof", "multi-dof"] and captured.err.strip().endswith("workbench: simulate interrupted")
    assert "workbench: warning: duration = 2 s: shorter than the metrics' 40 s window" in captured.err
    assert "two-dof: ssi=" in captured.out and f"two-dof: written to {tmp_path / 'two-dof'}/" in captured.out
    assert "multi-dof" not in captured.out and "results in" not in captured.out
    assert {p.name for p in (tmp_path / "two-dof").iterdir()} >= {"timeseries.csv", "metrics.json"}
    assert not (tmp_path / "multi-dof").exists()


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
