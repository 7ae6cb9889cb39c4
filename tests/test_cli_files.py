"""The command line with plant files, scenario files, the rom plant and `workbench linear`."""

import json
import math
from pathlib import Path

import pytest

from workbench.cli import main
from workbench.scenarios import load_scenario_file
from plants.validation import ConfigError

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
    assert rom["rom"] == {"of": "multi-dof", "order": 12, "error_bound_per_unit": pytest.approx(rom["rom"]["error_bound_per_unit"])}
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


def test_linear_needs_a_phase_for_the_paper_plants(capsys):
    assert main(["linear", "--plant", "two-dof"]) == 2
    assert "needs the drilling phase" in capsys.readouterr().err
