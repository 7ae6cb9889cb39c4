"""What a study found: each case judged over the whole rig, the verdict matrix and its findings in words.

Pure functions of the collected cases (:func:`workbench.study.reporting.collect`): the verdict of each
case (:mod:`workbench.analysis.verdict`, thresholds from the study file's ``[verdict]``), a matrix of
controllers × scenarios with one cell per plant, each marked where the plant's verdict differs from
the reference plant's on the same case, and sentences generated from those data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from workbench.analysis.verdict import CRITERIA, PASS, Thresholds, applies, failures

__all__ = ["judge", "criterion_column", "Cell", "verdict_matrix", "findings", "MISMATCH_METRICS", "grid_columns",
           "Row", "each_row", "case_key"]

#: Metrics whose largest difference from the reference the findings name: (metric, label, unit, scale).
MISMATCH_METRICS = (
    ("ssi", "ssi", "", 1.0),
    ("tracking_rms_relative", "bit tracking RMS", "% of the set-point", 100.0),
    ("omega_td_oscillation", "top-drive oscillation", "", 1.0),
    ("torque_oscillation", "surface-torque oscillation", "", 1.0),
    ("saturation_fraction", "time at the torque limit", "% of the window", 100.0),
)


class Row(dict):
    """One case of a frame as a mapping from column to value that also reads its columns as attributes
    (``row.plant``, ``row["grid.wob_kN"]``)."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None


def each_row(frame) -> list[Row]:
    """The rows of ``frame`` in order, as :class:`Row` (what ``DataFrame.iterrows`` gives, 20-50× faster:
    it builds a Series per row)."""
    return [Row(r) for r in frame.to_dict("records")]


def criterion_column(criterion) -> str:
    """The ``cases.csv`` column of a criterion: ``fails.<name with underscores>``."""
    return "fails." + criterion.name.replace(" ", "_").replace("-", "_")


def grid_columns(frame) -> list[str]:
    """The columns of ``frame`` (``cases.csv``) that hold a grid key (``grid.wob_kN``, ...)."""
    return [c for c in frame.columns if c.startswith("grid.")]


def judge(frame, thresholds: Thresholds):
    """``frame`` with a ``verdict`` column (``pass``, the failed criteria, or ``run failed``) and one
    column per criterion: True where the case fails it, False where it passes, None where it does not
    apply (its metric is missing: no drive, no solver) or the run failed."""
    frame = frame.copy()
    verdicts, columns = [], {criterion_column(c): [] for c in CRITERIA}
    for row in each_row(frame):
        metrics = {c.metric: row.get(c.metric) for c in CRITERIA}
        ok = row.status == "ok"
        failed = failures(metrics, thresholds) if ok else ()
        verdicts.append((", ".join(failed) or PASS) if ok else "run failed")
        for c in CRITERIA:
            value = metrics[c.metric]
            columns[criterion_column(c)].append((c.name in failed) if ok and applies(value) else None)
    frame["verdict"] = verdicts
    for name, values in columns.items():
        frame[name] = values
    return frame


@dataclass(frozen=True)
class Cell:
    """One plant's verdicts in one (controller, scenario) cell of the matrix.

    ``passed`` of ``total`` cases pass (one case each without a grid; ``failed_runs`` of them did not
    run); ``disagree`` of them have a verdict (pass or fail) other than the reference plant's on the
    same case; ``verdict`` is the single case's verdict (the grid's: "k/n pass"); ``case_id`` the
    single case's id, else ""."""

    plant: str
    passed: int
    total: int
    failed_runs: int
    disagree: int
    compared: int
    verdict: str
    case_id: str

    @property
    def state(self) -> str:
        """``pass``, ``fail``, ``mixed`` (a grid with some of each) or ``error`` (no case ran)."""
        ran = self.total - self.failed_runs
        if ran == 0:
            return "error"
        return "pass" if self.passed == ran else "fail" if self.passed == 0 else "mixed"


def case_key(row, grid) -> tuple:
    """(controller, scenario, grid values) of a case: what makes two plants' cases the same case."""
    return (row.controller, row.scenario, *[row[g] for g in grid])


def verdict_matrix(judged, reference: str, plants: list[str]) -> dict:
    """{(controller, scenario): [Cell per plant in ``plants`` order]} over the cases of ``judged``
    (:func:`judge`), each compared with ``reference`` case by case (same controller, scenario, grid point)."""
    grid = grid_columns(judged)
    ref = {case_key(r, grid): r.verdict for r in each_row(judged[judged.plant == reference])}
    matrix = {}
    for (controller, scenario), group in judged.groupby(["controller", "scenario"], sort=False):
        cells = []
        for plant in plants:
            g = group[group.plant == plant]
            ran = g[g.status == "ok"]
            passed = int((ran.verdict == PASS).sum())
            pairs = [(r.verdict, ref.get(case_key(r, grid))) for r in each_row(ran)]
            pairs = [(v, w) for v, w in pairs if w not in (None, "run failed")]
            disagree = sum((v == PASS) != (w == PASS) for v, w in pairs)
            single = len(g) == 1
            verdict = g.verdict.iloc[0] if single else f"{passed}/{len(ran)} pass"
            cells.append(Cell(plant, passed, len(g), len(g) - len(ran), disagree, len(pairs), verdict,
                              g.id.iloc[0] if single else ""))
        matrix[(controller, scenario)] = cells
    return matrix


def _where(row, grid) -> str:
    point = ", ".join(f"{g[5:]}={row[g]}" for g in grid)
    return f"{row.controller} on {row.scenario}" + (f" ({point})" if point else "")


def _grouped(items: list[tuple[str, str]], grid) -> str:
    """"controller (scenario, scenario at k grid points)" for each controller, in first-seen order."""
    by: dict = {}
    for controller, scenario in items:
        by.setdefault(controller, []).append(scenario)
    parts = []
    for controller, scenarios in by.items():
        counted = {s: scenarios.count(s) for s in dict.fromkeys(scenarios)}
        named = [f"{s} at {n} grid points" if grid and n > 1 else s for s, n in counted.items()]
        parts.append(f"{controller} ({', '.join(named)})")
    return "; ".join(parts)


def _misleads(judged, reference: str, plant: str, grid) -> str | None:
    """How ``plant``'s verdicts differ from the reference's, in words (None where it is the reference)."""
    if plant == reference:
        return None
    ok = judged[judged.status == "ok"]
    ref = {case_key(r, grid): r for r in each_row(ok[ok.plant == reference])}
    optimistic, pessimistic, compared = [], [], 0
    for r in each_row(ok[ok.plant == plant]):
        base = ref.get(case_key(r, grid))
        if base is None:
            continue
        compared += 1
        if r.verdict == PASS and base.verdict != PASS:
            optimistic.append((r.controller, r.scenario))
        elif r.verdict != PASS and base.verdict == PASS:
            pessimistic.append((r.controller, r.scenario))
    if not compared:
        return None
    if not optimistic and not pessimistic:
        return f"**{plant}** agrees with the reference ({reference}) on all {compared} compared cases."
    parts = []
    if optimistic:
        parts.append(f"too optimistic in {len(optimistic)} (passes where {reference} fails): "
                     + _grouped(optimistic, grid))
    if pessimistic:
        parts.append(f"too pessimistic in {len(pessimistic)} (fails where {reference} passes): "
                     + _grouped(pessimistic, grid))
    return (f"**{plant}** disagrees with {reference} on {len(optimistic) + len(pessimistic)} of {compared} cases — "
            + "; ".join(parts) + ".")


def _largest_mismatches(judged, reference: str, grid) -> list[str]:
    ok = judged[judged.status == "ok"]
    ref = {case_key(r, grid): r for r in each_row(ok[ok.plant == reference])}
    out = []
    for metric, label, unit, scale in MISMATCH_METRICS:
        if metric not in ok.columns:
            continue
        best = None
        for r in each_row(ok[ok.plant != reference]):
            base = ref.get(case_key(r, grid))
            if base is None:
                continue
            value, against = float(r[metric]), float(base[metric])
            if not (math.isfinite(value) and math.isfinite(against)):
                continue
            if best is None or abs(value - against) > abs(best[0] - best[1]):
                best = (value, against, r)
        if best is not None and best[0] != best[1]:
            value, against, r = best
            suffix = f" {unit}" if unit else ""
            out.append(f"{label}: {r.plant} {value * scale:.3g} against {against * scale:.3g}{suffix} "
                       f"({_where(r, grid)})")
    return out


def findings(judged, reference: str, plants: list[str]) -> list[str]:
    """The study's findings in a few sentences, generated from ``judged`` (:func:`judge`)."""
    grid = grid_columns(judged)
    ok = judged[judged.status == "ok"]
    lines = []
    scores = {}
    for controller, group in judged.groupby("controller", sort=False):
        scores[controller] = (int((group.verdict == PASS).sum()), len(group))
    everywhere = [c for c, (p, n) in scores.items() if p == n]
    if everywhere:
        lines.append("Passes on every fidelity in every scenario: " + ", ".join(f"**{c}**" for c in everywhere) + ".")
    else:
        best = max(scores, key=lambda c: scores[c][0] / scores[c][1])
        lines.append(f"No controller passes on every fidelity in every scenario; the closest is **{best}** "
                     f"({scores[best][0]} of {scores[best][1]} cases).")
    ref_only = [c for c, group in ok.groupby("controller", sort=False)
                if (group[group.plant == reference].verdict == PASS).all() and c not in everywhere
                and (group.plant == reference).any()]
    if ref_only:
        lines.append(f"Passes on the reference ({reference}) in every scenario, but not on every cheaper plant: "
                     + ", ".join(f"**{c}**" for c in ref_only) + ".")
    for plant in plants:
        sentence = _misleads(judged, reference, plant, grid)
        if sentence:
            lines.append(sentence)
    mismatches = _largest_mismatches(judged, reference, grid)
    if mismatches:
        lines.append(f"Largest mismatch against {reference}, per metric: " + "; ".join(mismatches) + ".")
    failed = judged[judged.status != "ok"]
    if len(failed):
        lines.append(f"{len(failed)} case(s) did not run; their errors are in cases.csv and under Failed cases.")
    return lines
