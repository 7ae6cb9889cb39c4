"""A study's report: ``cases.csv``, ``report.md`` and a self-contained ``report.html``.

Verdict: each case is judged over the whole rig (:mod:`workbench.analysis.verdict`: the bit, the top
drive, the string, the actuator and the controller), with the thresholds of the study file's
``[verdict]`` table; ``cases.csv`` has the verdict and one column per criterion. The report opens with
the verdict matrix (controllers × scenarios, a cell per plant, marked where a plant's verdict differs
from the reference plant's) and the findings generated from the data (:mod:`workbench.study.findings`).
The fidelity-mismatch table compares every plant with the study's reference plant, case by case (same
controller, scenario and grid point); relative differences are shown where the reference value is at
least ``RELATIVE_FLOOR``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.analysis.verdict import CRITERIA, PASS
from workbench.study import report_html as web
from workbench.study.case_warnings import reissue
from workbench.study.findings import case_key, each_row, findings, grid_columns, judge, verdict_matrix
from workbench.study.plan import plan
from workbench.study.uncertainty import BANDS, SAMPLE_KEY, percentiles, rank_correlations, stick_slip_probability

__all__ = ["collect", "write_report", "map_values", "fatigue_lines", "METRICS", "TIMINGS", "CASE_COLUMNS"]

#: A relative difference is shown only where the reference value is at least this (metrics are O(1)).
RELATIVE_FLOOR = 0.01
#: Metrics shown in the mismatch table (all metrics are in cases.csv).
METRICS = ("ssi", "stick_fraction", "omega_bit_peak_ratio", "tracking_rms", "omega_td_oscillation",
           "torque_oscillation")
#: The unit of each mismatch-table metric.
_UNITS = {"ssi": "–", "stick_fraction": "–", "omega_bit_peak_ratio": "–", "tracking_rms": "rad/s",
          "omega_td_oscillation": "–", "torque_oscillation": "–"}
#: The report's case table: (metric, header with unit, scale from the metric's SI value).
CASE_COLUMNS = (
    ("ssi", "ssi [–]", 1.0),
    ("stick_fraction", "stick fraction [–]", 1.0),
    ("tracking_rms_relative", "bit tracking RMS [% of ω_D]", 100.0),
    ("omega_td_oscillation", "ω_td oscillation [–]", 1.0),
    ("torque_oscillation", "torque oscillation [–]", 1.0),
    ("torque_surface_range", "surface torque range [kN·m]", 1e-3),
    ("saturation_fraction", "at torque/voltage limit [% of window]", 100.0),
    ("rate_limit_fraction", "at rate limit [% of window]", 100.0),
    ("nmpc_failure_fraction", "NMPC failed solves [% of samples]", 100.0),
    ("fallback_fraction", "on fallback [% of samples]", 100.0),
)
_ID = ("id", "plant", "controller", "design", "scenario")
#: Measurements of the machine, not of the case: in timings.csv, not in cases.csv (which is then
#: identical wherever the cases ran).
TIMINGS = ("wall_time", "solve_time_median", "solve_time_p95", "solve_time_p99", "solve_time_max", "deadline_misses")


def collect(out, timings: bool = False, raised: bool = False):
    """Every case result in ``out/cases`` as a pandas DataFrame, one row per case, in a fixed order;
    with ``timings``, also the wall and solve times of :data:`TIMINGS`; with ``raised``, a ``warnings`` column:
    the messages of the warnings each case raised (:mod:`workbench.study.case_warnings`)."""
    import pandas as pd

    rows = []
    for path in sorted((Path(out) / "cases").glob("*/metrics.json")):
        record = json.loads(path.read_text())
        row = {k: record[k] for k in _ID}
        row.update({f"grid.{k}": v for k, v in record["grid"].items()})
        row["status"] = record["status"]
        row["error"] = record.get("error", "")
        row["code_fingerprint"] = record.get("code_fingerprint", "")
        row.update({k: v for k, v in record.get("metrics", {}).items() if timings or k not in TIMINGS})
        if timings:
            row["wall_time"] = record.get("wall_time")
        if raised:
            row["warnings"] = [w["message"] for w in record.get("warnings", [])]
        rows.append(row)
    frame = pd.DataFrame(rows)
    if frame.empty:
        return frame
    grid = sorted(c for c in frame.columns if c.startswith("grid."))
    return frame.sort_values(["plant", "controller", "scenario", *grid, "id"], kind="stable").reset_index(drop=True)


def _stored(out, case_id) -> dict:
    """Case ``case_id``'s stored result (its ``metrics.json``)."""
    return json.loads((Path(out) / "cases" / case_id / "metrics.json").read_text())


def _fmt(value, digits=3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}f}" if abs(value) < 1e4 else f"{value:.3g}"


def _percent(ratio) -> str:
    return "–" if math.isnan(ratio) else f"{100 * ratio:.1f} %"


def _group_key(values) -> tuple:
    """A grouping and sorting key of grid values: NaN as None, sorted last (as pandas' groupby sorts)."""
    return tuple((True, 0) if v is None or (isinstance(v, float) and math.isnan(v)) else (False, v) for v in values)


def _mismatch_rows(judged, reference):
    """Per (controller, scenario, grid point), in sorted order: every plant's metrics next to the reference's."""
    grid = grid_columns(judged)
    groups: dict = {}
    for r in each_row(judged[judged.status == "ok"]):
        groups.setdefault(_group_key(case_key(r, grid)), []).append(r)
    rows = []
    for key in sorted(groups):
        group = groups[key]
        ref = next((r for r in group if r.plant == reference), None)
        if ref is None:
            continue
        for r in group:
            cells = {"controller": r.controller, "scenario": r.scenario,
                     "grid": ", ".join(f"{g[5:]}={r[g]}" for g in grid),
                     "plant": r.plant, "differs": (r.verdict == PASS) != (ref.verdict == PASS), "verdict": r.verdict,
                     "id": r.id}
            for m in METRICS:
                value, base = float(r.get(m, math.nan)), float(ref.get(m, math.nan))
                cells[m] = value
                cells[f"d_{m}"] = value - base
                cells[f"r_{m}"] = (value - base) / abs(base) if abs(base) >= RELATIVE_FLOOR else math.nan
            rows.append(cells)
    return rows


def _save(fig, out, kind: str, controller: str, scenario: str) -> str:
    """Lay out and write ``fig`` to out/figures; returns its file name."""
    fig.tight_layout()
    name = _figure_name(kind, controller, scenario)
    fig.savefig(Path(out) / "figures" / name, dpi=90)
    return name


def _figure_name(kind: str, controller: str, scenario: str) -> str:
    """The file name in out/figures of a figure of ``kind`` for a controller and scenario."""
    return f"{kind}_{controller}_{scenario}.png".replace("/", "_").replace("@", "_at_")


def fatigue_lines(profiles: dict) -> dict:
    """The fatigue figure's lines, label -> :func:`workbench.analysis.fatigue.damage_rates`, from ``profiles``:
    plant -> [(its case's grid point in words, its rates), ...]. A plant of one case is one line; of several
    along the same stations, their worst per station (the largest stress range and damage rate), labelled
    "worst of N cases"; of several whose stations differ (a grid that changes the string), one line each."""
    lines = {}
    for plant, cases in profiles.items():
        if len(cases) == 1:
            lines[plant] = cases[0][1]
        elif all(np.array_equal(c["depth"], cases[0][1]["depth"]) for _, c in cases):
            lines[f"{plant}: worst of {len(cases)} cases"] = {
                "depth": cases[0][1]["depth"],
                **{k: np.max([c[k] for _, c in cases], axis=0) for k in ("stress_range_max", "damage_rate")}}
        else:
            lines.update({f"{plant}: {point}": rates for point, rates in cases})
    return lines


def _figure_overlays(judged, out, figures: dict) -> None:
    """Per controller and scenario, every plant's time histories overlaid and, after them all, the fatigue
    along the string of every plant that has stations (each case's stored result read once)."""
    from workbench.plotting import fatigue_figure, new_figure

    ok = judged[judged.status == "ok"]
    along = {}
    for (controller, scenario), group in ok.groupby(["controller", "scenario"], sort=True):
        fig, axes = new_figure(3, 1, figsize=(8, 6.5), sharex=True)
        profiles, counts, labelled, grid = {}, group.plant.value_counts(), set(), grid_columns(group)
        for r in each_row(group):
            record = _stored(out, r.id)
            if record.get("fatigue"):
                point = ", ".join(f"{g[5:]} = {r[g]:g}" for g in grid if isinstance(r[g], (int, float))
                                  and not math.isnan(r[g]))
                profiles.setdefault(r.plant, []).append(
                    (point, {k: np.asarray(v) for k, v in record["fatigue"].items()}))
            s = record.get("series")
            if not s:
                continue
            # one legend entry a plant: its verdict, or for several cases (samples) their number
            label = "_nolegend_" if r.plant in labelled else (
                f"{r.plant}: {r.verdict}" if counts[r.plant] == 1 else f"{r.plant}: {counts[r.plant]} cases")
            labelled.add(r.plant)
            axes[0].plot(s["t"], s["omega_bit"], lw=0.9, label=label)
            axes[1].plot(s["t"], s["omega_td"], lw=0.9, label=label)
            axes[2].plot(s["t"], np.asarray(s["torque_surface"]) / 1e3, lw=0.9, label=label)
        axes[0].set_ylabel("ω_bit [rad/s]")
        axes[1].set_ylabel("ω_td [rad/s]")
        axes[2].set_ylabel("surface torque [kN·m]")
        axes[2].set_xlabel("t [s]")
        axes[0].legend(fontsize=8, loc="upper right")
        axes[0].set_title(f"{controller} — {scenario}")
        for ax in axes:
            ax.grid(alpha=0.3)
        figures[(controller, scenario)] = ("overlay", f"{controller} — {scenario}",
                                           _save(fig, out, "overlay", controller, scenario))
        if rates := fatigue_lines(profiles):
            name = _figure_name("fatigue", controller, scenario)
            fatigue_figure(rates, Path(out) / "figures" / name, f"{controller} — {scenario}")
            along[("fatigue", controller, scenario)] = ("fatigue", f"fatigue along the string: {controller} — "
                                                        f"{scenario}", name)
    figures.update(along)


def _map_axes(frame, uncertain=()):
    """(x key, y key) of a grid with a speed and a WOB axis (neither of them an ``uncertain`` key), or None."""
    grid = [g for g in grid_columns(frame) if g[5:] not in uncertain]
    speed = next((g for g in grid if g[5:] in ("omega_rpm", "omega_d")), None)
    wob = next((g for g in grid if g[5:] in ("wob_kN", "wob")), None)
    return (speed, wob) if speed and wob else None


def map_values(cases, x: str, y: str, others=(), threshold: float | None = None):
    """(x values, y values, z[y, x]) of one plant's ``cases`` (rows of ``cases.csv``) over the grid columns ``x``
    and ``y``: each point's ssi, or with ``threshold`` (cases that sample each point) the fraction of its
    samples with ssi >= threshold; the worst (largest) over the values of the ``others`` grid columns."""
    xs, ys = np.sort(cases[x].unique()), np.sort(cases[y].unique())
    cells: dict = {}  # (row, column) -> {the other columns' values: the ssi of that point's cases}
    for r in each_row(cases):
        cell = cells.setdefault((np.searchsorted(ys, r[y]), np.searchsorted(xs, r[x])), {})
        cell.setdefault(tuple(r[o] for o in others), []).append(r.ssi)
    z = np.full((len(ys), len(xs)), np.nan)
    for cell, points in cells.items():
        z[cell] = max(max(v) if threshold is None else np.mean(np.asarray(v) >= threshold) for v in points.values())
    return xs, ys, z


def _figure_maps(judged, out, figures: dict, ssi_threshold: float, uncertain=()) -> None:
    """Per (controller, scenario): each plant's ssi over the WOB × speed grid, with its ssi threshold
    contour and a cross where the whole-rig verdict fails, and the plants' contours overlaid. With
    ``uncertain`` keys (a study with samples per grid point), each plant's probability of stick–slip over
    the grid instead, its 0.5 contour, a cross where any sample's verdict fails."""
    from workbench.plotting import new_figure

    axes_keys = _map_axes(judged, uncertain)
    if axes_keys is None:
        return
    sampled = bool(uncertain)
    xk, yk = axes_keys
    others = [g for g in grid_columns(judged) if g not in axes_keys and g[5:] not in (*uncertain, SAMPLE_KEY)]
    worst = (" worst over " + ", ".join(f"{g[5:]} ({judged[g].nunique()} values)" for g in others)) if others else ""
    ok = judged[judged.status == "ok"]
    for (controller, scenario), group in ok.groupby(["controller", "scenario"], sort=True):
        plants = sorted(group.plant.unique())
        fig, axes = new_figure(1, len(plants) + 1, figsize=(4.2 * (len(plants) + 1), 3.8), squeeze=False)
        overlay = axes[0, -1]
        for i, plant in enumerate(plants):
            g = group[group.plant == plant]
            xs, ys, z = map_values(g, xk, yk, others, ssi_threshold if sampled else None)
            top, level = (1.0, 0.5) if sampled else (2.0, ssi_threshold)
            ax = axes[0, i]
            mesh = ax.pcolormesh(xs, ys, np.clip(z, 0, top), shading="nearest", cmap="magma_r", vmin=0, vmax=top)
            if len(xs) > 1 and len(ys) > 1:
                ax.contour(xs, ys, z, levels=[level], colors="cyan", linewidths=1.5)
                overlay.contour(xs, ys, z, levels=[level], colors=[f"C{i}"], linewidths=1.5)
            failing = g[g.verdict != PASS]
            ax.scatter(failing[xk], failing[yk], marker="x", s=14, c="tab:green", linewidths=0.9,
                       label="verdict fails")
            overlay.plot([], [], color=f"C{i}", label=plant)
            ax.set_title(f"{plant}: {'P(stick–slip)' if sampled else 'ssi'}{worst} (× verdict fails)", fontsize=9)
            ax.set_xlabel(xk[5:])
            ax.set_ylabel(yk[5:])
            fig.colorbar(mesh, ax=ax, fraction=0.05)
        overlay.set_title("P(stick–slip) = 0.5 boundaries" if sampled else f"ssi = {ssi_threshold:g} boundaries",
                          fontsize=9)
        overlay.set_xlabel(xk[5:])
        overlay.legend(fontsize=8)
        fig.suptitle(f"{controller} — {scenario}", fontsize=10)
        figures[(controller, scenario)] = ("map", f"{controller} — {scenario} (map)",
                                           _save(fig, out, "map", controller, scenario))


def _sample_groups(judged, spec):
    """(the grid columns that make a point, [(the point's first row, its sample rows)] in sorted order) of a
    study with ``[uncertainty]``: the samples of each plant, controller, scenario and grid point."""
    sampled = {f"grid.{k}" for k in (*spec.uncertainty.keys, SAMPLE_KEY)}
    point = [g for g in grid_columns(judged) if g not in sampled]
    groups: dict = {}
    for r in each_row(judged):
        groups.setdefault(_group_key((r.plant, r.controller, r.scenario, *[r[g] for g in point])), []).append(r)
    return point, [(members[0], members) for _, members in sorted(groups.items())]


def _uncertainty_tables(judged, spec):
    """The uncertainty section's two tables, each (columns, rows), per plant, controller, scenario and grid
    point over its samples: the probability of stick–slip with its 95 % Wilson interval, ssi's percentiles
    and each uncertain parameter's Spearman rank correlation with ssi; and the percentiles of every judged
    metric (:data:`CASE_COLUMNS`). None without ``[uncertainty]``."""
    if spec.uncertainty is None:
        return None
    keys = spec.uncertainty.keys
    point, groups = _sample_groups(judged, spec)
    ident = ["plant", "controller", "scenario", *[g[5:] for g in point]]
    columns = [*ident, "samples ran", "stick–slip", "P(stick–slip) [95 % interval]", "ssi p5 / p50 / p95",
               *[f"ρ(ssi, {k})" for k in keys]]
    metrics = [(m, header, scale) for m, header, scale in CASE_COLUMNS if m in judged.columns]
    band_columns = [*ident, *[f"{header}: p{' / p'.join(str(b) for b in BANDS)}" for _, header, _ in metrics]]
    rows, bands = [], []
    for first, members in groups:
        ran = [m for m in members if m.status == "ok"]
        ssi = [m.ssi if m.status == "ok" else math.nan for m in members]
        p = stick_slip_probability(ssi, spec.verdict.ssi)
        rho = rank_correlations({k: [m[f"grid.{k}"] for m in members] for k in keys}, ssi)
        where = [first.plant, first.controller, first.scenario,
                 *[f"{first[g]:g}" if isinstance(first[g], (int, float)) else str(first[g]) for g in point]]
        rows.append([*where, f"{p['samples'] - p['missing']} / {p['samples']}", str(p["stick_slip"]),
                     f"{_fmt(p['probability'], 2)} [{_fmt(p['low'], 2)}, {_fmt(p['high'], 2)}]",
                     f"{_fmt(p['ssi_p5'])} / {_fmt(p['ssi_p50'])} / {_fmt(p['ssi_p95'])}",
                     *[_fmt(rho[k], 2) for k in keys]])
        bands.append([*where, *[" / ".join(_fmt(v * scale) for v in percentiles([m[metric] for m in ran]))
                                for metric, _, scale in metrics]])
    return (columns, rows), (band_columns, bands)


def _design_matrix(judged):
    """{controller name: (designs, plants, {(design, plant): "passed/total, worst ssi"})} for controllers
    run with several designs."""
    ok = judged[judged.status == "ok"].copy()
    ok["name"] = ok.controller.str.split("@").str[0]
    out = {}
    for name, group in ok.groupby("name", sort=True):
        if group.design.nunique() < 2 and (group.design == "").all():
            continue
        cells = {}
        for r in each_row(group):
            cells.setdefault((r.design or "own plant", r.plant), []).append((r.verdict == PASS, float(r.ssi)))
        designs = sorted({d for d, _ in cells})
        plants = sorted({p for _, p in cells})
        out[name] = (designs, plants, {k: f"{sum(passed for passed, _ in v)}/{len(v)} pass, ssi ≤ {_fmt(max(x for _, x in v))}"
                                       for k, v in cells.items()})
    return out


def _versions() -> str:
    from workbench.provenance import code_fingerprint, stack_versions, workbench_version

    stack = ", ".join(f"{k} {v}" for k, v in stack_versions().items())
    return f"workbench {workbench_version()} (code {code_fingerprint()}); {stack}"




def _order(judged, spec) -> tuple[list[str], list[str], list[str]]:
    """(controllers, scenarios, plants) in the study file's order (cases' scenario names as they ran)."""
    controllers = [c.label for c in spec.controllers if (judged.controller == c.label).any()]
    scenarios = list(dict.fromkeys(judged.scenario))
    plants = [p.label for p in spec.plants if (judged.plant == p.label).any()]
    return controllers, scenarios, plants


def _md_matrix(matrix, controllers, scenarios, reference) -> list[str]:
    lines = ["| controller | " + " | ".join(scenarios) + " |", "|---|" + "---|" * len(scenarios)]
    for controller in controllers:
        cells = []
        for scenario in scenarios:
            parts = []
            for c in matrix.get((controller, scenario), []):
                if c.total == 0:
                    continue
                text = web.codes(c.verdict) if c.total == 1 else f"{c.passed}/{c.total - c.failed_runs}"
                mark = " ≠" if c.disagree else ""
                parts.append(f"{c.plant} {text}{mark}")
            cells.append(" · ".join(parts))
        lines.append(f"| {controller} | " + " | ".join(cells) + " |")
    lines += ["", "✓ passes every criterion; codes name the failed criteria ("
              + ", ".join(f"{code} {name}" for name, code in web.CODES.items())
              + f"); k/n: grid points passing; ≠ the verdict differs from {reference}'s on the same case."]
    return lines


def _thresholds_md(thresholds) -> list[str]:
    lines = ["| criterion | judges | fails when | threshold |", "|---|---|---|---|"]
    for c in CRITERIA:
        lines.append(f"| {c.name} | {c.part} | `{c.metric}` >= | {getattr(thresholds, c.metric):g} |")
    return lines


@dataclass(frozen=True)
class _Contents:
    """What both renderings of the report show."""

    spec: object
    out: Path
    judged: object
    reference: str
    command: str
    lede: str
    controllers: list
    scenarios: list
    plants: list
    matrix: dict
    findings: list
    rows: list
    designs: dict
    figures: dict
    uncertainty: tuple | None  # the uncertainty section's two tables (probability, metric bands), or None
    raised: list  # the warnings section's rows: (message, cases raising it, where), or empty


def write_report(spec, out, reference: str, command: str, cases=None) -> Path:
    """Write cases.csv, figures, report.md and report.html into ``out`` for the study's ``cases`` (its planned
    :class:`~workbench.study.plan.Case` list; planned here if not given); returns the HTML path."""
    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    stored = collect(out, timings=True, raised=True)  # each case's file read once (it keeps its time series)
    # Only this study file's cases: results of an earlier version of it, or of another study run into the same
    # folder, stay on disk (a later run may need them again) but are counted and left out of the report.
    planned = {c.id for c in (plan(spec) if cases is None else cases)}
    timed = stored[stored.id.isin(planned)] if not stored.empty else stored
    others = len(stored) - len(timed)
    aside = (f" {others} other result(s) in {out / 'cases'} are not cases of this study file (an earlier version "
             "of it, or another study run into this folder) and are left out." if others else "")
    frame = timed.drop(columns=[c for c in (*TIMINGS, "warnings") if c in timed.columns])
    judged = judge(frame, spec.verdict) if not frame.empty else frame
    judged.to_csv(out / "cases.csv", index=False, float_format="%.10g")
    if not timed.empty:
        columns = ["id", "plant", "controller", "scenario", *[c for c in TIMINGS if c in timed.columns]]
        timed[columns].to_csv(out / "timings.csv", index=False, float_format="%.6g")
    if judged.empty:
        (out / "report.md").write_text(f"# Study: {spec.name}\n\n{spec.description}\n\nNo case has finished yet.{aside}\n")
        (out / "report.html").write_text(web.page(spec.name, [f"<h1>Study: {web.inline(spec.name)}</h1>",
                                                              f"<p>No case has finished yet.{web.inline(aside)}</p>"]))
        return out / "report.html"
    controllers, scenarios, plants = _order(judged, spec)
    figures: dict = {}
    uncertain = spec.uncertainty.keys if spec.uncertainty is not None else ()
    if _map_axes(judged, uncertain) is None:
        _figure_overlays(judged, out, figures)
    _figure_maps(judged, out, figures, spec.verdict.ssi, uncertain)
    n_ok = int((judged.status == "ok").sum())
    raised = _raised(timed)
    warned = int(timed.warnings.map(bool).sum())
    lede = (f"{len(judged)} cases ({n_ok} ran); reference plant **{reference}**; each case judged over the whole "
            f"rig (the bit, the top drive, the string, the actuator, the controller) over the last {spec.window:g} s "
            f"of {spec.duration:g} s; ssi = (max ω_bit − min ω_bit)/(2·mean ω_bit)."
            + (f" {warned} case(s) raised warnings: see Warnings." if warned else "") + aside)
    contents = _Contents(spec, out, judged, reference, command, lede, controllers, scenarios, plants,
                         verdict_matrix(judged, reference, plants), findings(judged, reference, plants),
                         _mismatch_rows(judged, reference), _design_matrix(judged), figures,
                         _uncertainty_tables(judged, spec), raised)
    (out / "report.md").write_text("\n".join(_markdown(contents)))
    (out / "report.html").write_text(_html(contents))
    reissue(spec.name, {message: count for message, count, _ in raised}, len(timed))
    return out / "report.html"


def _raised(timed) -> list[tuple[str, int, str]]:
    """Each distinct warning of the cases (in the order of the cases first raising it): its message, how many
    cases raised it, and where (plant / controller / scenario, with a count where several grid points did)."""
    where: dict[str, dict[str, int]] = {}
    for r in each_row(timed):
        for message in r.warnings:
            at = where.setdefault(message, {})
            key = f"{r.plant} / {r.controller} / {r.scenario}"
            at[key] = at.get(key, 0) + 1
    return [(message, sum(at.values()), "; ".join(k + (f" ({n} cases)" if n > 1 else "") for k, n in at.items()))
            for message, at in where.items()]


def _markdown(c: _Contents) -> list[str]:
    spec, judged, reference, rows, designs, figures = c.spec, c.judged, c.reference, c.rows, c.designs, c.figures
    md = [f"# Study: {spec.name}", "", spec.description, "", c.lede, "", "## Verdict matrix", ""]
    md += _md_matrix(c.matrix, c.controllers, c.scenarios, reference)
    md += ["", "## Findings", ""] + [f"- {line}" for line in c.findings] + [""]
    md += ["## Criteria", ""] + _thresholds_md(spec.verdict) + [""]
    if c.uncertainty is not None:
        (u_columns, u_rows), (b_columns, b_rows) = c.uncertainty
        u = spec.uncertainty
        md += ["## Uncertainty", "", f"{u.samples} samples per point ({u.design}, seed {u.seed}) of "
               + ", ".join(p.label for p in u.parameters)
               + f"; stick–slip: ssi >= {spec.verdict.ssi:g}; interval: Wilson score, 95 %; ρ: Spearman's rank "
               "correlation with ssi.", "", "| " + " | ".join(u_columns) + " |", "|" + "---|" * len(u_columns)]
        md += ["| " + " | ".join(row) + " |" for row in u_rows] + [""]
        md += [f"Every judged metric over the samples (percentiles {', '.join(str(b) for b in BANDS)}):", "",
               "| " + " | ".join(b_columns) + " |", "|" + "---|" * len(b_columns)]
        md += ["| " + " | ".join(row) + " |" for row in b_rows] + [""]
    if designs:
        md += ["## Design versus evaluation (verdicts over the study's scenarios)", ""]
        for name, (design_labels, plants, cells) in designs.items():
            md += [f"**{name}**", "", "| designed on \\ run on | " + " | ".join(plants) + " |",
                   "|---|" + "---|" * len(plants)]
            for d in design_labels:
                md.append(f"| {d} | " + " | ".join(cells.get((d, p), "–") for p in plants) + " |")
            md.append("")
    has_grid = any(r["grid"] for r in rows)
    header = "| controller | scenario |" + (" grid |" if has_grid else "") + " plant | " \
        + " | ".join(f"{m} | Δ | Δ rel" for m in METRICS) + " | verdict |"
    md += ["## Fidelity mismatch (each plant against the reference)", "", header,
           "|" + "---|" * (4 + has_grid + 3 * len(METRICS))]
    for r in rows:
        cells = " | ".join(f"{_fmt(r[m])} | {_fmt(r['d_' + m])} | {_percent(r['r_' + m])}" for m in METRICS)
        mark = " ≠ reference" if r["differs"] else ""
        grid = f" {r['grid']} |" if has_grid else ""
        md.append(f"| {r['controller']} | {r['scenario']} |{grid} {r['plant']} | {cells} | {r['verdict']}{mark} |")
    md += ["", "## Figures", ""] + [f"### {title}\n\n![{title}](figures/{name})\n" for _, title, name in figures.values()]
    failed = judged[judged.status != "ok"]
    if len(failed):
        md += ["## Failed cases", ""] + [f"- {r.plant} / {r.controller} / {r.scenario}: {r.error}"
                                         for r in each_row(failed)]
    if c.raised:
        md += ["", "## Warnings", "", "Raised while the cases ran (each case's metrics.json keeps its own):", ""]
        md += [f"- {message} — {count} case(s): {where}" for message, count, where in c.raised]
    md += ["", "## Provenance", ""] + _provenance(judged, c.command)
    return md


def _provenance(judged, command) -> list[str]:
    produced = sorted({str(c) for c in judged.get("code_fingerprint", [])})
    lines = [f"Command: `{command}`", "", f"Report written by: {_versions()}", ""]
    if produced:
        lines += ["Cases computed by code " + ", ".join(f"`{c}`" for c in produced) + " (each case's metrics.json "
                  "names its code fingerprint and the versions of the numerical stack).", ""]
    return lines


def _case_rows(judged) -> tuple[list[str], list[list]]:
    grid = grid_columns(judged)
    columns = ["controller", "scenario", *[g[5:] for g in grid], "plant", "verdict",
               *[header for metric, header, _ in CASE_COLUMNS if metric in judged.columns], "case"]
    rows = []
    for r in each_row(judged):
        values = [r.controller, r.scenario, *[r[g] for g in grid], r.plant, r.verdict]
        for metric, _, scale in CASE_COLUMNS:
            if metric in judged.columns:
                value = r[metric]
                values.append(None if value is None or (isinstance(value, float) and math.isnan(value))
                              else float(value) * scale)
        values.append(r.id)
        rows.append(values)
    return columns, rows


def _mismatch_table(rows) -> tuple[list[str], list[list]]:
    has_grid = any(r["grid"] for r in rows)
    columns = ["controller", "scenario", *(["grid"] if has_grid else []), "plant"]
    for m in METRICS:
        columns += [f"{m} [{_UNITS[m]}]", f"Δ {m} [{_UNITS[m]}]", f"Δ {m} [%]"]
    columns += ["verdict", "differs from reference"]
    out = []
    for r in rows:
        values = [r["controller"], r["scenario"], *([r["grid"]] if has_grid else []), r["plant"]]
        for m in METRICS:
            values += [r[m], r["d_" + m], 100 * r["r_" + m]]
        values += [r["verdict"], "≠" if r["differs"] else ""]
        out.append(values)
    return columns, out


def _html(c: _Contents) -> str:
    spec, judged, reference, figures = c.spec, c.judged, c.reference, c.figures
    links = {key: web.anchor("fig", kind, *key) for key, (kind, _, _) in figures.items()}
    body = [f"<h1>Study: {web.inline(spec.name)}</h1>", f'<p class="lede">{web.inline(c.lede)}</p>',
            '<div class="first"><div class="m"><h2>Verdict matrix</h2>'
            + web.matrix(c.matrix, c.controllers, c.scenarios, c.plants, reference, links)
            + '</div><div class="f"><h2>Findings</h2><ul class="findings">'
            + "".join(f"<li>{web.inline(line)}</li>" for line in c.findings) + "</ul></div></div>"]
    if spec.description:
        body.append(f"<p>{web.inline(spec.description)}</p>")
    criteria = [[k.name, k.part, k.metric, f"{getattr(spec.verdict, k.metric):g}"] for k in CRITERIA]
    body.append("<h2>Criteria</h2>" + web.table("criteria", ["criterion", "judges", "fails when metric ≥",
                                                             "threshold [–]"], criteria, "Thresholds of this study"))
    if c.uncertainty is not None:
        (u_columns, u_rows), (b_columns, b_rows) = c.uncertainty
        body.append("<h2>Uncertainty</h2>" + web.table("uncertainty", u_columns, u_rows,
                                                       f"P(stick–slip) over {spec.uncertainty.samples} samples per point")
                    + web.table("bands", b_columns, b_rows, "Every judged metric over the samples: percentiles"))
    columns, case_rows = _case_rows(judged)
    body.append("<h2>Cases</h2>" + web.table("cases", columns, case_rows, "Every case, judged"))
    for name, (design_labels, design_plants, cells) in c.designs.items():
        table_rows = [[d, *[cells.get((d, p), "–") for p in design_plants]] for d in design_labels]
        body.append(f"<h2>Design versus evaluation: {web.inline(name)}</h2>"
                    + web.table(web.anchor("design", name), ["designed on \\ run on", *design_plants], table_rows,
                                "Verdicts over the study's scenarios"))
    columns, mismatch = _mismatch_table(c.rows)
    body.append("<h2>Fidelity mismatch</h2>" + web.table("mismatch", columns, mismatch,
                                                         f"Each plant against {reference}, case by case"))
    body.append("<h2>Figures</h2>" + "".join(web.figure(title, links[key], c.out / "figures" / name)
                                             for key, (_, title, name) in figures.items()))
    failed = judged[judged.status != "ok"]
    if len(failed):
        body.append("<h2>Failed cases</h2>" + web.table("failed", ["plant", "controller", "scenario", "error"],
                                                        [[r.plant, r.controller, r.scenario, r.error]
                                                         for r in each_row(failed)], "Cases that did not run"))
    if c.raised:
        body.append("<h2>Warnings</h2>" + web.table("warnings", ["warning", "cases", "where"],
                                                    [list(row) for row in c.raised], "Raised while the cases ran"))
    body.append("<h2>Provenance</h2>" + "".join(f"<p>{web.inline(line)}</p>"
                                                for line in _provenance(judged, c.command) if line))
    return web.page(f"Study: {spec.name}", body)
