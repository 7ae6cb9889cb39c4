"""A study's warnings are its cases' (workbench.study.case_warnings): recorded per case wherever the case ran
(serially, on local processes, on a Dask worker that runs several), listed in the report, re-issued once
after the run, and the recording keeps the filters' meaning and is safe across threads."""

from __future__ import annotations

import json
import threading
import warnings
from pathlib import Path

import pytest

from plants.sources import PlantSource
from workbench import study, tune
from workbench.cli import main
from workbench.study.case_warnings import CaseWarning, recording

# A ROM of order 2 of a 10-DOF chain balanced in the voltage channel: its steady gain misses the chain's
# (plants.rom.SteadyGainWarning), one plant of two, two controllers, two grid points: 4 of 8 cases warn.
# (The two plants, as a study's [[plants]] or a tuning's [[design]] tables.)
PLANTS = """
[[{table}]]
name = "rom"
label = "rom2"
set = {{ "rom.order" = 2, "rom.of" = "multi-dof", "n_dof" = 10 }}

[[{table}]]
name = "multi-dof"
label = "full"
set = {{ "n_dof" = 10 }}
"""
STUDY = """
name = "warned"
description = "a ROM whose steady gain misses its plant's"
duration = 6.0
window = 5.0
reference = "full"
scenarios = ["phase2-stick-slip"]
""" + PLANTS.format(table="plants") + """
[[controllers]]
name = "open-loop"

[[controllers]]
name = "soft-speed"

[grid]
wob_kN = [60, 100]
"""
OVERRIDES = {"rom.order": 2, "rom.of": "multi-dof", "n_dof": 10}


def _raised_by_building() -> list[str]:
    """The independent reference: what building the ROM raises, caught by Python's own recorder."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        PlantSource("rom", "rom").build(2, dict(OVERRIDES))
    return [str(w.message) for w in caught]


def _stored(out: Path) -> dict[str, list[list[str]]]:
    """Per plant label, each of its cases' recorded warning messages."""
    by_plant: dict[str, list[list[str]]] = {}
    for path in sorted((out / "cases").glob("*/metrics.json")):
        record = json.loads(path.read_text())
        by_plant.setdefault(record["plant"], []).append([w["message"] for w in record["warnings"]])
    return by_plant


@pytest.fixture(scope="module")
def expected() -> list[str]:
    messages = _raised_by_building()
    assert len(messages) == 1 and "steady gain" in messages[0], messages  # the study's premise
    return messages


@pytest.mark.timeout(240)
@pytest.mark.parametrize("where", ["serial", "jobs2", "dask"])
def test_every_case_records_its_warnings_wherever_it_ran(where, expected, tmp_path):
    """Each ROM case records the plant's warning, though the plant is built once per process and cached (before
    the recording, a worker printed it once, or, on Dask, only to its own log); the others record none."""
    path = tmp_path / "warned.toml"
    path.write_text(STUDY)
    spec = study.load(path)
    with warnings.catch_warnings(record=True) as after:
        warnings.simplefilter("always")
        if where == "dask":
            from distributed import LocalCluster

            with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
                study.run(spec, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False)
        else:
            study.run(spec, tmp_path / "out", jobs=1 if where == "serial" else 2, progress=False)
    stored = _stored(tmp_path / "out")
    assert stored == {"rom2": [expected] * 4, "full": [[]] * 4}, stored
    reissued = [str(w.message) for w in after if issubclass(w.category, CaseWarning)]
    assert reissued == [f"4 of 8 cases of 'warned': {expected[0]}"], reissued
    others = [str(w.message) for w in after if not issubclass(w.category, CaseWarning)]
    assert others == [], others  # the plan's building of the plant does not print it a second time
    report = (tmp_path / "out" / "report.md").read_text()
    assert f"- {expected[0]} — 4 case(s): rom2 / open-loop / phase2-stick-slip (2 cases); " \
           "rom2 / soft-speed / phase2-stick-slip (2 cases)" in report
    assert "4 case(s) raised warnings: see Warnings." in report
    assert 'id="warnings"' in (tmp_path / "out" / "report.html").read_text()


@pytest.mark.timeout(120)
def test_the_command_line_prints_the_warning_once_after_the_report(expected, tmp_path, capsys):
    path = tmp_path / "warned.toml"
    path.write_text(STUDY)
    assert main(["study", "run", str(path), "--out", str(tmp_path / "out"), "--jobs", "1"]) == 0
    printed = capsys.readouterr()
    err = [line for line in printed.err.splitlines() if "workbench: warning" in line]
    assert err == [f"workbench: warning: 4 of 8 cases of 'warned': {expected[0]}"], err
    assert "8 cases: 8 run, 0 failed, 0 already done, 4 of those run with warnings (below)" in printed.out


TUNING = """
name = "warned-tuning"
description = "soft-speed tuned on a ROM whose steady gain misses its plant's, and on that plant"
controller = "soft-speed"
duration = 6.0
window = 5.0
scenarios = ["phase2-stick-slip"]
""" + PLANTS.format(table="design") + """
[search]
k = { low = 1.0, high = 12.0, log = true }

[optimiser]
trials = 2
batch = 2
seed = 0

[objective]
weigh = ["tracking_rms_relative"]

[constraints]
gain_margin = 1.5
"""


@pytest.mark.timeout(240)
def test_a_tuning_lists_its_design_cases_warnings_and_reissues_them_once(expected, tmp_path):
    """Every design case records the ROM's warning: the controller is built on the ROM (the first design plant)
    and run on each; the tuning report lists it with their count and the run re-issues it once (the margins'
    linearisation, which builds the plants again, adds nothing)."""
    path = tmp_path / "tune.toml"
    path.write_text(TUNING)
    with warnings.catch_warnings(record=True) as after:
        warnings.simplefilter("always")
        tune.run(tune.load(path), tmp_path / "out", jobs=1, progress=False, verify=False)
    stored = _stored(tmp_path / "out")
    cases = sum(len(v) for v in stored.values())
    assert cases >= 2 and stored == {"rom2": [expected] * (cases // 2), "full": [expected] * (cases // 2)}, stored
    assert f"{cases} of the {cases} design cases: {expected[0]}" in (tmp_path / "out" / "report.md").read_text()
    assert [str(w.message) for w in after] == [f"{cases} of {cases} cases of 'warned-tuning (design)': "
                                                f"{expected[0]}"], [str(w.message) for w in after]


def _warn(text: str, category=UserWarning) -> None:
    warnings.warn(text, category)  # one place in the code: Python's default filter shows it once per place


@pytest.mark.timeout(30)
def test_successive_recordings_each_get_a_warning_raised_at_the_same_place():
    """Python's "default" action shows a warning once per place; a recording starts that memory afresh."""
    with warnings.catch_warnings():
        warnings.resetwarnings()
        warnings.simplefilter("default")
        got = []
        for _ in range(3):
            with recording() as caught:
                _warn("same place")
                _warn("same place")
            got.append(caught)
    assert got == [[(UserWarning, "same place")]] * 3


@pytest.mark.timeout(30)
def test_a_recording_keeps_the_filters_meaning_and_nests():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("error", DeprecationWarning)
        shown_by = warnings.showwarning
        with recording() as outer:
            _warn("ignored", RuntimeWarning)
            with pytest.raises(DeprecationWarning):
                _warn("an error", DeprecationWarning)
            with recording() as inner:
                _warn("inner")
            _warn("outer")
        assert warnings.showwarning is shown_by  # put back by the last recording
    assert inner == [(UserWarning, "inner")] and outer == [(UserWarning, "outer")]


@pytest.mark.timeout(60)
def test_threads_recording_at_once_each_get_their_own_warnings():
    """Four threads all inside their recordings at once, each raising its own warnings, then leaving in the
    order they came (not the reverse): each gets exactly its own, and the hook is removed when the last leaves.
    (Python's catch_warnings, which is not thread-safe, gives every warning to the last thread to enter.)"""
    shown_by = warnings.showwarning
    inside, warned = threading.Barrier(4), threading.Barrier(4)
    left = [threading.Event() for _ in range(4)]
    results: dict[int, list] = {}

    def work(i: int) -> None:
        with recording() as caught:
            inside.wait(10)
            for k in range(200):
                _warn(f"thread {i}, {k % 3}")
            warned.wait(10)
            if i:
                left[i - 1].wait(10)
        left[i].set()
        results[i] = caught

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert results == {i: [(UserWarning, f"thread {i}, {k}") for k in range(3)] for i in range(4)}
    assert warnings.showwarning is shown_by
