"""Bad input to the distributed plant: one line naming what is wrong, exit status 2 (the command line)."""

from __future__ import annotations

import pytest

from workbench import cli

pytestmark = pytest.mark.timeout(120)

_FILE = """kind = "distributed"
[top_drive]
kind = "torque"
inertia = 2900.0
damping = 0.0
[string]
cells = {cells}
[[string.sections]]
length = 2270.0
outer_diameter = 0.146529
inner_diameter = 0.123024
shear_modulus = 61e9
density = 7850.0
[[string.sections]]
length = 230.0
outer_diameter = 0.2
inner_diameter = 0.1
shear_modulus = 67e9
density = 7850.0
[bit]
inertia = 1.0
damping = 0.0
radius = 0.155575
[friction]
mu_static = 0.8
mu_coulomb = 0.5
stribeck_decay = 0.9
[well]
measured_depth = {md}
inclination = {inc}
[string_friction]
mu_static = 0.3
kinetic_ratio = {ratio}
"""
_GOOD = {"cells": 1000, "md": "[0.0, 500.0, 1600.0, 4000.0]", "inc": "[0.0, 0.0, 60.0, 60.0]", "ratio": 0.65}


def _run(tmp_path, capsys, **changes):
    path = tmp_path / "well.toml"
    path.write_text(_FILE.format(**{**_GOOD, **changes}))
    code = cli.main(["simulate", "--plant-file", str(path), "--scenario", "aarsnes-shor-startup", "--controller", "pi", "--duration", "0.1",
                     "--no-plots", "--out", str(tmp_path / "out")])
    return code, capsys.readouterr().err


def test_a_good_file_runs(tmp_path, capsys):
    code, err = _run(tmp_path, capsys)
    assert code == 0, err


@pytest.mark.parametrize("changes, expected", [
    ({"md": "[0.0, 500.0, 400.0, 4000.0]"}, "well.measured_depth[2] = 400.0: expected depths that increase"),
    ({"inc": "[0.0, 0.0, 60.0, 181.0]"}, "well.inclination[3] = 181.0: expected degrees within 0–180"),
    ({"inc": "[0.0, -1.0, 60.0, 60.0]"}, "well.inclination[1] = -1.0: expected degrees within 0–180"),
    ({"md": "[0.0, 500.0, 1600.0, 2000.0]"}, "string length 2500 m: longer than the well survey, which ends at 2000 m"),
    ({"ratio": 1.2}, "string_friction.kinetic_ratio = 1.2: expected a ratio in (0, 1]"),
    ({"ratio": 0.0}, "string_friction.kinetic_ratio = 0.0: expected a ratio in (0, 1]"),
    ({"cells": 10**14}, "cells = 100000000000000: needs an estimated"),
])
def test_bad_input_is_one_line_and_status_2(tmp_path, capsys, changes, expected):
    code, err = _run(tmp_path, capsys, **changes)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert expected in err, err
    assert "well.toml" in err  # the file is named


def test_bad_catalog_settings_are_one_line_and_status_2(tmp_path, capsys):
    for key, value, expected in (("string.measured_depth", "5000", "longer than the well survey"),
                                 ("cells", "1e14", "needs an estimated"),
                                 ("string_friction.kinetic_ratio", "-0.5", "expected a ratio in (0, 1]"),
                                 ("string_friction.stribeck_decay", "-1", "string_friction.stribeck_decay")):
        code = cli.main(["simulate", "--plant", "aarsnes-shor-well-b", "--scenario", "aarsnes-shor-startup",
                         "--set", f"{key}={value}", "--no-plots", "--out", str(tmp_path)])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and expected in err, (key, err)


def test_profiles_are_written_at_the_times_asked_and_refused_where_they_cannot_be(tmp_path, capsys):
    """`--profiles`: one profile per time asked, at that time; its top node turns at the top drive's recorded
    speed. A time after the run's end and two times on one cell step were skipped or merged without a word."""
    import numpy as np

    run = ["simulate", "--plant", "aarsnes-shor-well-b", "--scenario", "aarsnes-shor-startup", "--controller",
           "soft-speed", "--duration", "1", "--no-plots"]
    assert cli.main([*run, "--profiles", "0.5,1", "--out", str(tmp_path / "ok")]) == 0
    capsys.readouterr()
    rows = np.loadtxt(tmp_path / "ok" / "aarsnes-shor-well-b" / "profiles.csv", delimiter=",", skiprows=1)
    assert sorted(set(rows[:, 0])) == [0.5, 1.0] and np.all(np.diff(rows[rows[:, 0] == 0.5, 1]) > 0)
    series = np.genfromtxt(tmp_path / "ok" / "aarsnes-shor-well-b" / "timeseries.csv", delimiter=",", names=True)
    for t in (0.5, 1.0):
        top = rows[(rows[:, 0] == t) & (rows[:, 1] == 0.0)]
        assert top[0, 2] == pytest.approx(series["omega_td"][np.argmin(abs(series["t"] - t))], rel=1e-9, abs=1e-12)
    for times, expected in (("0.5,5", "--profiles: 5 s is after the run's end at 1 s"),
                            ("0.5,0.5002", "0.5 and 0.5002 s fall on one cell step")):
        out = tmp_path / times
        assert cli.main([*run, "--profiles", times, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and expected in err, err
        assert not out.exists()
