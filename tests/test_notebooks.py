"""The notebooks (issue 7) run top to bottom headless, short horizon, and their widget callbacks work.

Each notebook is executed by nbclient with WORKBENCH_NOTEBOOK_SHORT=1; a cell the test appends then
drives the widgets (setting a slider's value, clicking a button) and checks that the callback ran
with those values. Any cell that raises fails the test.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parent.parent / "studies" / "notebooks"

#: notebook → the cell that exercises its callbacks through the widgets.
EXERCISE = {
    "tune_soft_speed.ipynb": """
sliders["plant"].value = "rom16"
sliders["k"].value = 8.0
assert LAST["plant"] == "rom16" and LAST["run"].controller.config()["k"] == 8.0, LAST
assert LAST["run"].stability is not None and LAST["run"].metrics["ssi"] >= 0.0
button.click()
assert set(LAST["compare"]) == {"two-dof", "rom16", "multi-dof"}
sliders["plant"].value = "well-b-distributed"
assert LAST["plant"] == "well-b-distributed" and LAST["run"].metrics["fatigue_damage_rate_max"] >= 0.0
button.click()
assert set(LAST["compare"]) == {"well-b-2dof", "well-b-200dof", "well-b-distributed"}
""",
    "model_reduction.ipynb": """
controls["order"].value = 8
assert LAST["order"] == 8
controls["channel"].value = "voltage->torque_surface"
assert LAST["channel"] == "voltage->torque_surface"
assert set(LAST["metrics"]) == set(ORDERS)
""",
    "fidelity_explorer.ipynb": """
pickers["metric"].value = "tracking_rms"
assert LAST["metric"] == "tracking_rms"
other = [s for s in pickers["scenario"].options if s != LAST["scenario"]][0]
pickers["scenario"].value = other
assert LAST["scenario"] == other and len(LAST["rows"]) == 2
""",
    "robust_tuning.ipynb": """
assert len(history) == 8 and (OUT / "tuned.toml").is_file() and (OUT / "pareto.png").is_file()
pickers["scenario"].value = "phase2-stick-slip"
assert LAST["plant"] == "multi-dof" and LAST["scenario"] == "phase2-stick-slip"
assert set(LAST["maps"]) == {"soft-speed-default", "soft-speed-tuned"} and LAST["maps"]["soft-speed-tuned"].shape == (3, 3)
""",
    "nmpc_tuning.ipynb": """
knobs["weight_rate"].value = 0.5
view.manual_button.click()
assert LAST["settings"]["weight_rate"] == 0.5 and LAST["plan"] is not None
assert LAST["metrics"]["solve_time_median"] > 0.0
""",
}


#: notebook → the prefix of the temporary folder it writes its results to when it is given none.
OUTPUT_PREFIX = {"fidelity_explorer.ipynb": "fidelity_explorer_", "robust_tuning.ipynb": "robust_tuning_"}


def _execute(name: str, study_dir: Path, scratch: Path, monkeypatch) -> None:
    book = nbformat.read(NOTEBOOKS / name, as_version=4)
    assert all(not c.get("outputs") for c in book.cells if c.cell_type == "code"), "commit notebooks without outputs"
    book.cells.append(nbformat.v4.new_code_cell(EXERCISE[name]))
    environment = {"WORKBENCH_NOTEBOOK_SHORT": "1", "MPLBACKEND": "Agg", "STUDY_DIR": str(study_dir),
                   "TMPDIR": str(scratch)}  # the kernel's temporary folders go to the test's, removed by pytest
    for key, value in environment.items():
        monkeypatch.setenv(key, value)  # the kernel inherits the environment
    NotebookClient(book, timeout=240, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(EXERCISE))
def test_notebook_runs_and_its_widgets_work(name, tmp_path, monkeypatch):
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    machine_tmp = Path(tempfile.gettempdir())
    prefix = OUTPUT_PREFIX.get(name)
    before = set(machine_tmp.glob(f"{prefix}*")) if prefix else set()
    _execute(name, tmp_path / "study", scratch, monkeypatch)  # no study there: fidelity_explorer runs studies/paper.toml (short)
    if prefix:  # its results went to the test's folder, none left in the machine's
        assert len(list(scratch.glob(f"{prefix}*"))) == 1
        assert set(machine_tmp.glob(f"{prefix}*")) == before


def test_every_notebook_is_exercised():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == sorted(EXERCISE)
