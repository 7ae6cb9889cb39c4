"""The command line with plant files, scenario files, the rom plant and `workbench linear`."""

import json
import math
from pathlib import Path

import pytest

from plants.validation import ConfigError
from workbench.cli import main
from workbench.sim.scenarios import load_scenario_file

ROOT = Path(__file__).resolve().parents[1]
PAPER_FILE = str(ROOT / "studies" / "plant_files" / "paper-phase2-200dof.toml")
SCENARIO_FILE = str(ROOT / "studies" / "scenario_files" / "phase2-heavy.toml")


def test_scenario_file_units():
    s = load_scenario_file(SCENARIO_FILE)
    assert s.omega_d == pytest.approx(124 * 2 * math.pi / 60) and s.wob == 120e3 and s.phase == 2


@pytest.mark.parametrize("text, words", [
    ("omega_d = 1.0\n", "missing wob"),
    ("omega_d = 1.0\nwob = 1e4\nomega_rpm = 3.0\n", "not both"),
    ("omega_d = 1.0\nwob = -3.0\n", "wob = -3.0"),
    ("omega_d = 1.0\nwob = 1e4\nspeed = 2\n", "unknown key 'speed'"),
    ("omega_d = 1.0\nwob = 1e4\nphase = 3\n", "phase = 3"),
    ("omega_d = [1\n", "not valid TOML"),
])
def test_bad_scenario_files(tmp_path, text, words):
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="s.toml") as err:
        load_scenario_file(path)
    assert words in str(err.value)


def test_simulate_plant_file_rom_and_scenario_file(tmp_path, capsys):
    status = main(["simulate", "--plant", "rom", "--plant-file", PAPER_FILE, "--scenario-file", SCENARIO_FILE,
                   "--set", "rom.order=12", "--set", "n_dof=100", "--duration", "10", "--out", str(tmp_path), "--no-plots"])
    assert status == 0
    rom = json.loads((tmp_path / "rom" / "metrics.json").read_text())["config"]["plant"]
    assert rom["rom"] == {"of": "multi-dof", "order": 12, "channels": "command", "error_bound_per_unit": pytest.approx(rom["rom"]["error_bound_per_unit"])}
    assert rom["n_disks"] == 100  # n_dof went to the plant being reduced
    from_file = json.loads((tmp_path / "paper-phase2-200dof" / "metrics.json").read_text())["config"]
    assert from_file["plant"]["n_disks"] == 200 and from_file["scenario"]["wob"] == 120e3


def test_plant_file_overrides_and_unknown_keys(tmp_path, capsys):
    assert main(["simulate", "--plant-file", PAPER_FILE, "--scenario", "phase2-smooth", "--set", "bit.radius=0.15",
                 "--duration", "5", "--out", str(tmp_path), "--no-plots"]) == 0
    cfg = json.loads((tmp_path / "paper-phase2-200dof" / "metrics.json").read_text())["config"]
    assert cfg["plant"]["bit"]["radius"] == 0.15
    assert main(["simulate", "--plant-file", PAPER_FILE, "--scenario", "phase2-smooth", "--set", "bit.colour=1",
                 "--out", str(tmp_path), "--no-plots"]) == 2
    assert "bit.colour" in capsys.readouterr().err
    assert main(["simulate", "--plant-file", str(tmp_path / "nope.toml"), "--scenario", "phase2-smooth",
                 "--out", str(tmp_path)]) == 2
    assert "no such file" in capsys.readouterr().err


def test_linear_json_keys(capsys):
    assert main(["linear", "--plant", "navarro-lopez-2dof", "--scenario", "navarro-lopez-stick-slip", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert {"natural_frequencies_hz", "wave_speed", "impedance", "equilibria", "hankel_singular_values"} <= set(report)
    assert report["wave_speed"] is None and report["impedance"] is None  # no pipe sections
    assert [e["stable"] for e in report["equilibria"]] == [False, True]
    assert main(["linear", "--plant-file", PAPER_FILE, "--scenario", "phase2-stick-slip", "--modes", "3", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert len(report["natural_frequencies_hz"]) == 3
    assert report["impedance"] == pytest.approx(1.884e-5 * math.sqrt(79.6e9 * 7850), rel=1e-12)  # ≈ 471
    assert report["wave_speed"] == pytest.approx(math.sqrt(79.6e9 / 7850), rel=1e-12)  # ≈ 3184 m/s


def test_linear_text_gives_each_section_from_the_top(capsys):
    """The text answer formats the wave speed and impedance of each section, in the file's order, as the JSON's."""
    pipe_file = str(ROOT / "studies" / "plant_files" / "pipe-hwdp-collars.toml")
    assert main(["linear", "--plant-file", pipe_file, "--scenario", "phase2-smooth"]) == 0
    lines = capsys.readouterr().out.splitlines()
    impedance = [math.pi * (0.127**4 - 0.1086**4) / 32, math.pi * (0.127**4 - 0.0762**4) / 32,
                 math.pi * (0.2032**4 - 0.0714**4) / 32]  # I_p of the pipe, the heavy-weight pipe, the collars
    impedance = [ip * math.sqrt(79.6e9 * 7850) for ip in impedance]  # ≈ 297, 556, 4120
    c = math.sqrt(79.6e9 / 7850)
    assert f"wave speed [m/s] (sections from the top): {c:.5g}, {c:.5g}, {c:.5g}" in lines
    assert "impedance [N·m·s/rad] (sections from the top): " + ", ".join(f"{z:.5g}" for z in impedance) in lines


def test_linear_needs_a_phase_for_the_paper_plants(capsys):
    assert main(["linear", "--plant", "two-dof"]) == 2
    err = capsys.readouterr().err
    assert "needs the drilling phase" in err and "--scenario phase2-smooth" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("edit, words", [
    (("elements = 198", "elements = 0"), "elements = 0"),
    (("length = 2000.0", "length = -2000.0"), "length = -2000.0"),
    (("polar_moment = 1.884e-5 # m⁴", "outer_diameter = 0.1\ninner_diameter = 0.12"), "inner_diameter = 0.12"),
    (("radius = 0.2032", "radius = 0.0"), "bit.radius = 0.0"),
    (("radius = 0.2032", 'radius = "0.2032"'), "bit.radius = '0.2032': expected a number, got text"),
    (("damping = 40.0 ", "dampin = 40.0 "), "unknown key 'dampin'"),
])
def test_bad_plant_file_on_the_command_line(tmp_path, capsys, edit, words):
    text = Path(PAPER_FILE).read_text()
    assert edit[0] in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    assert main(["linear", "--plant-file", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "bad.toml" in err


def test_chain_with_inconsistent_lists_and_no_ground_damping(tmp_path, capsys):
    base = """
[top_drive]
kind = "torque"
inertia = 2000.0
damping = {td}
[chain]
inertias = [100.0]
stiffness = {k}
damping = [10.0, 10.0]
[bit]
inertia = 400.0
damping = {bit}
radius = 0.15
[friction]
mu_static = 0.8
mu_coulomb = 0.5
stribeck_decay = 0.9
"""
    path = tmp_path / "chain.toml"
    path.write_text(base.format(td=425.0, k="[900.0]", bit=50.0))
    assert main(["linear", "--plant-file", str(path)]) == 2
    assert "chain.stiffness has 1 entries: expected 2" in capsys.readouterr().err
    path.write_text(base.format(td=0.0, k="[900.0, 900.0]", bit=0.0))
    assert main(["reduce", "--plant-file", str(path), "--order", "2", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "rigid-body mode" in err
