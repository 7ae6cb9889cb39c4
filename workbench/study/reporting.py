"""A study's report: ``cases.csv``, ``report.md`` and a self-contained ``report.html``.

Verdict: a run is called stick–slip when ``ssi`` >= :data:`STICK_SLIP_SSI`
over the analysis window (the mitigation criterion the tests use). The
fidelity-mismatch table compares every plant with the study's reference
plant, case by case (same controller, scenario and grid point); relative
differences are shown where the reference value is at least
:data:`RELATIVE_FLOOR`.
"""

from __future__ import annotations

import base64
import html
import json
import math
import platform
from pathlib import Path

import numpy as np

__all__ = ["collect", "write_report", "STICK_SLIP_SSI", "METRICS", "TIMINGS"]

STICK_SLIP_SSI = 0.15
#: A relative difference is shown only where the reference value is at least this (metrics are O(1)).
RELATIVE_FLOOR = 0.01
#: Metrics shown in the mismatch table (all metrics are in cases.csv).
METRICS = ("ssi", "stick_fraction", "omega_bit_peak_ratio", "tracking_rms")
_ID = ("id", "plant", "controller", "design", "scenario")
#: Verdict differences named in the summary, per plant (the table marks them all).
_LISTED = 8
#: Measurements of the machine, not of the case: in timings.csv, not in cases.csv (which is then
#: identical wherever the cases ran).
TIMINGS = ("wall_time", "solve_time_median", "solve_time_p95", "solve_time_max")


def collect(out, timings: bool = False):
    """Every case result in ``out/cases`` as a pandas DataFrame, one row per case, in a fixed order;
    with ``timings``, also the wall and solve times of :data:`TIMINGS`."""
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
        rows.append(row)
    frame = pd.DataFrame(rows)
    if frame.empty:
        return frame
    grid = sorted(c for c in frame.columns if c.startswith("grid."))
    return frame.sort_values(["plant", "controller", "scenario", *grid, "id"], kind="stable").reset_index(drop=True)


def _series(out, case_id):
    return json.loads((Path(out) / "cases" / case_id / "metrics.json").read_text()).get("series")


def _fmt(value, digits=3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}f}" if abs(value) < 1e4 else f"{value:.3g}"


def _percent(ratio) -> str:
    return "–" if math.isnan(ratio) else f"{100 * ratio:.1f} %"


def _verdict(ssi) -> str:
    return "stick–slip" if ssi >= STICK_SLIP_SSI else "smooth"


def _mismatch_rows(frame, reference):
    """Per (controller, scenario, grid point): every plant's metrics next to the reference's."""
    grid = [c for c in frame.columns if c.startswith("grid.")]
    ok = frame[frame.status == "ok"]
    rows = []
    for key, group in ok.groupby(["controller", "scenario", *grid], sort=True, dropna=False):
        ref = group[group.plant == reference]
        if ref.empty:
            continue
        ref = ref.iloc[0]
        for _, r in group.iterrows():
            cells = {"controller": key[0], "scenario": key[1], "grid": ", ".join(f"{g[5:]}={r[g]}" for g in grid),
                     "plant": r.plant, "differs": _verdict(r.ssi) != _verdict(ref.ssi), "verdict": _verdict(r.ssi)}
            for m in METRICS:
                value, base = float(r[m]), float(ref[m])
                cells[m] = value
                cells[f"d_{m}"] = value - base
                cells[f"r_{m}"] = (value - base) / abs(base) if abs(base) >= RELATIVE_FLOOR else math.nan
            rows.append(cells)
    return rows


def _summary(frame, reference, rows) -> list[str]:
    ok = frame[frame.status == "ok"]
    lines = []
    for controller, group in ok.groupby("controller", sort=True):
        parts = []
        for plant, g in group.groupby("plant", sort=True):
            good = int((g.ssi < STICK_SLIP_SSI).sum())
            parts.append(f"{plant} {good}/{len(g)}")
        lines.append(f"**{controller}** runs smooth (ssi < {STICK_SLIP_SSI}) in " + ", ".join(parts) + " cases.")
    wrong = [r for r in rows if r["differs"]]
    if wrong:
        by_plant = {}
        for r in wrong:
            by_plant.setdefault(r["plant"], []).append(r)
        for plant, items in sorted(by_plant.items()):
            examples = "; ".join(f"{r['controller']} on {r['scenario']}{' (' + r['grid'] + ')' if r['grid'] else ''}: "
                                 f"{r['verdict']}, reference says otherwise" for r in items[:_LISTED])
            more = f"; and {len(items) - _LISTED} more" if len(items) > _LISTED else ""
            lines.append(f"The verdict of **{plant}** differs from {reference}'s in {len(items)} case(s) — "
                         f"{examples}{more}.")
    else:
        lines.append(f"Every plant's verdict agrees with the reference ({reference}) in every compared case.")
    failed = frame[frame.status != "ok"]
    if len(failed):
        lines.append(f"{len(failed)} case(s) failed; their errors are in cases.csv.")
    return lines


def _save(fig, out, kind: str, controller: str, scenario: str) -> str:
    """Lay out and write ``fig`` to out/figures; returns its file name."""
    fig.tight_layout()
    name = f"{kind}_{controller}_{scenario}.png".replace("/", "_").replace("@", "_at_")
    fig.savefig(Path(out) / "figures" / name, dpi=90)
    return name


def _figure_overlays(frame, out, figures: dict) -> None:
    from workbench.plotting import new_figure

    ok = frame[frame.status == "ok"]
    for (controller, scenario), group in ok.groupby(["controller", "scenario"], sort=True):
        fig, axes = new_figure(3, 1, figsize=(8, 6.5), sharex=True)
        for _, r in group.iterrows():
            s = _series(out, r.id)
            if not s:
                continue
            axes[0].plot(s["t"], s["omega_bit"], lw=0.9, label=r.plant)
            axes[1].plot(s["t"], s["omega_td"], lw=0.9, label=r.plant)
            axes[2].plot(s["t"], np.asarray(s["torque_surface"]) / 1e3, lw=0.9, label=r.plant)
        axes[0].set_ylabel("ω_bit [rad/s]")
        axes[1].set_ylabel("ω_td [rad/s]")
        axes[2].set_ylabel("surface torque [kN·m]")
        axes[2].set_xlabel("t [s]")
        axes[0].legend(fontsize=8, loc="upper right")
        axes[0].set_title(f"{controller} — {scenario}")
        for ax in axes:
            ax.grid(alpha=0.3)
        figures[f"{controller} — {scenario}"] = _save(fig, out, "overlay", controller, scenario)


def _map_axes(frame):
    """(x key, y key) of a grid with a speed and a WOB axis, or None."""
    grid = [c for c in frame.columns if c.startswith("grid.")]
    speed = next((g for g in grid if g[5:] in ("omega_rpm", "omega_d")), None)
    wob = next((g for g in grid if g[5:] in ("wob_kN", "wob")), None)
    return (speed, wob) if speed and wob else None


def _figure_maps(frame, out, figures: dict) -> None:
    from workbench.plotting import new_figure

    axes_keys = _map_axes(frame)
    if axes_keys is None:
        return
    xk, yk = axes_keys
    ok = frame[frame.status == "ok"]
    for (controller, scenario), group in ok.groupby(["controller", "scenario"], sort=True):
        plants = sorted(group.plant.unique())
        fig, axes = new_figure(1, len(plants) + 1, figsize=(4.2 * (len(plants) + 1), 3.8), squeeze=False)
        overlay = axes[0, -1]
        for i, plant in enumerate(plants):
            g = group[group.plant == plant]
            xs, ys = np.sort(g[xk].unique()), np.sort(g[yk].unique())
            z = np.full((len(ys), len(xs)), np.nan)
            for _, r in g.iterrows():
                z[np.searchsorted(ys, r[yk]), np.searchsorted(xs, r[xk])] = r.ssi
            ax = axes[0, i]
            mesh = ax.pcolormesh(xs, ys, np.clip(z, 0, 2), shading="nearest", cmap="magma_r", vmin=0, vmax=2)
            if len(xs) > 1 and len(ys) > 1:
                ax.contour(xs, ys, z, levels=[STICK_SLIP_SSI], colors="cyan", linewidths=1.5)
                overlay.contour(xs, ys, z, levels=[STICK_SLIP_SSI], colors=[f"C{i}"], linewidths=1.5)
            overlay.plot([], [], color=f"C{i}", label=plant)
            ax.set_title(f"{plant}: ssi", fontsize=9)
            ax.set_xlabel(xk[5:])
            ax.set_ylabel(yk[5:])
            fig.colorbar(mesh, ax=ax, fraction=0.05)
        overlay.set_title(f"ssi = {STICK_SLIP_SSI} boundaries", fontsize=9)
        overlay.set_xlabel(xk[5:])
        overlay.legend(fontsize=8)
        fig.suptitle(f"{controller} — {scenario}", fontsize=10)
        figures[f"{controller} — {scenario} (map)"] = _save(fig, out, "map", controller, scenario)


def _design_matrix(frame):
    """{controller name: (designs, plants, {(design, plant): ssi})} for controllers run with several designs."""
    ok = frame[frame.status == "ok"].copy()
    ok["name"] = ok.controller.str.split("@").str[0]
    out = {}
    for name, group in ok.groupby("name", sort=True):
        if group.design.nunique() < 2 and (group.design == "").all():
            continue
        cells = {}
        for _, r in group.iterrows():
            cells.setdefault((r.design or "own plant", r.plant), []).append(float(r.ssi))
        designs = sorted({d for d, _ in cells})
        plants = sorted({p for _, p in cells})
        out[name] = (designs, plants, {k: max(v) for k, v in cells.items()})
    return out


def _versions() -> str:
    from workbench.provenance import code_fingerprint, stack_versions, workbench_version

    stack = ", ".join(f"{k} {v}" for k, v in stack_versions().items())
    return f"workbench {workbench_version()} (code {code_fingerprint()}); {stack}"


def write_report(spec, out, reference: str, command: str) -> Path:
    """Write cases.csv, figures, report.md and report.html into ``out``; returns the HTML path."""
    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    frame = collect(out)
    frame.to_csv(out / "cases.csv", index=False, float_format="%.10g")
    timed = collect(out, timings=True)
    if not timed.empty:
        columns = ["id", "plant", "controller", "scenario", *[c for c in TIMINGS if c in timed.columns]]
        timed[columns].to_csv(out / "timings.csv", index=False, float_format="%.6g")
    rows = _mismatch_rows(frame, reference) if not frame.empty else []
    figures: dict = {}
    if not frame.empty:
        if _map_axes(frame) is None:
            _figure_overlays(frame, out, figures)
        _figure_maps(frame, out, figures)
    summary = _summary(frame, reference, rows) if not frame.empty else ["No case has finished yet."]
    matrix = _design_matrix(frame) if not frame.empty else {}

    md = [f"# Study: {spec.name}", "", spec.description, "",
          f"{len(frame)} cases ({int((frame.status == 'ok').sum()) if len(frame) else 0} ok); reference plant "
          f"**{reference}**; verdict stick–slip when ssi >= {STICK_SLIP_SSI} over the last {spec.window:g} s of "
          f"{spec.duration:g} s.", "", "## Summary", ""] + [f"- {line}" for line in summary] + [""]
    if matrix:
        md += ["## Design versus evaluation (worst ssi over the study's scenarios)", ""]
        for name, (designs, plants, cells) in matrix.items():
            md += [f"**{name}**", "", "| designed on \\ run on | " + " | ".join(plants) + " |",
                   "|---|" + "---|" * len(plants)]
            for d in designs:
                md.append(f"| {d} | " + " | ".join(_fmt(cells.get((d, p))) for p in plants) + " |")
            md.append("")
    has_grid = any(r["grid"] for r in rows)
    header = "| controller | scenario |" + (" grid |" if has_grid else "") + " plant | " \
        + " | ".join(f"{m} | Δ | Δ rel" for m in METRICS) + " | verdict |"
    md += ["## Fidelity mismatch (each plant against the reference)", "", header,
           "|" + "---|" * (4 + has_grid + 3 * len(METRICS))]
    for r in rows:
        cells = " | ".join(f"{_fmt(r[m])} | {_fmt(r['d_' + m])} | {_percent(r['r_' + m])}" for m in METRICS)
        mark = " ⚠ differs" if r["differs"] else ""
        grid = f" {r['grid']} |" if has_grid else ""
        md.append(f"| {r['controller']} | {r['scenario']} |{grid} {r['plant']} | {cells} | {r['verdict']}{mark} |")
    md += ["", "## Figures", ""] + [f"### {title}\n\n![{title}](figures/{name})\n" for title, name in figures.items()]
    failed = frame[frame.status != "ok"] if len(frame) else frame
    if len(failed):
        md += ["## Failed cases", ""] + [f"- {r.plant} / {r.controller} / {r.scenario}: {r.error}" for _, r in failed.iterrows()]
    produced = sorted({str(c) for c in frame.get("code_fingerprint", [])}) if len(frame) else []
    md += ["", "## Provenance", "", f"Command: `{command}`", "", f"Report written by: {_versions()}", "",
           "Cases computed by code " + ", ".join(f"`{c}`" for c in produced) + " (each case's metrics.json "
           "names its code fingerprint and the versions of the numerical stack)." if produced else "", ""]
    (out / "report.md").write_text("\n".join(md))
    (out / "report.html").write_text(_html(md, out))
    return out / "report.html"


def _html(md_lines: list[str], out: Path) -> str:
    """A self-contained HTML rendering of the Markdown report (tables, headings, lists, embedded PNGs)."""
    body, in_table, in_list = [], False, False
    for line in md_lines:
        for piece in line.split("\n"):
            if piece.startswith("|"):
                if set(piece.replace("|", "").strip()) <= {"-"}:
                    continue
                cells = [html.escape(c.strip()) for c in piece.strip("|").split("|")]
                if not in_table:
                    body.append("<table><tr>" + "".join(f"<th>{c}</th>" for c in cells) + "</tr>")
                    in_table = True
                else:
                    cls = ' class="differs"' if "⚠" in piece else ""
                    body.append(f"<tr{cls}>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
                continue
            if in_table:
                body.append("</table>")
                in_table = False
            if piece.startswith("- "):
                if not in_list:
                    body.append("<ul>")
                    in_list = True
                body.append(f"<li>{_inline(piece[2:])}</li>")
                continue
            if in_list:
                body.append("</ul>")
                in_list = False
            if piece.startswith("#"):
                level = len(piece) - len(piece.lstrip("#"))
                body.append(f"<h{level}>{html.escape(piece[level:].strip())}</h{level}>")
            elif piece.startswith("!["):
                name = piece[piece.rindex("](") + 2: piece.rindex(")")]
                data = base64.b64encode((out / name).read_bytes()).decode()
                body.append(f'<p><img alt="{html.escape(name)}" src="data:image/png;base64,{data}"></p>')
            elif piece.strip():
                body.append(f"<p>{_inline(piece)}</p>")
    if in_table:
        body.append("</table>")
    if in_list:
        body.append("</ul>")
    style = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}"
             "table{border-collapse:collapse;font-size:12px;margin:1em 0}td,th{border:1px solid #ccc;padding:2px 6px;"
             "text-align:right}th{background:#eee}tr.differs td{background:#fde2e2}img{max-width:100%}")
    return f"<!doctype html><html><head><meta charset='utf-8'><title>report</title><style>{style}</style></head><body>" \
        + "\n".join(body) + "</body></html>"


def _inline(text: str) -> str:
    """Escape, then **bold** and `code`."""
    text = html.escape(text)
    parts = text.split("**")
    text = "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts))
    parts = text.split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))
