"""The tuning report (``OUT/report.md`` and the self-contained ``OUT/report.html``): the setup, the default
against the tuned controller on the design plants, the search's figures, and P(stick–slip) over the
verification map on every plant, the verification plants included."""

from __future__ import annotations

import math
from pathlib import Path

from workbench.study import report_html as H
from workbench.tune.spec import MARGINS, TuneSpec

__all__ = ["write_report"]

_TOP = 10
#: The figures' titles, by their keys in ``figures``.
_TITLES = {"history": "The search: the primary objective per trial", "pareto": "The trade-off on the design plants",
           "map": "P(stick–slip) over the verification map, default against tuned"}


def _n(value, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float) and math.isinf(value):
        return "∞"
    return f"{value:.{digits}g}" if isinstance(value, float) else str(value)


def _setup(spec: TuneSpec) -> list[tuple[str, str]]:
    u = spec.uncertainty
    ranges = ", ".join(f"{r.key} ∈ [{_n(r.low)}, {_n(r.high)}]" + (" (log)" if r.log else "")
                       + (" (integer)" if r.integer else "") + (f" step {_n(r.step)}" if r.step else "")
                       for r in spec.search)
    bounds = ", ".join(f"{n} ≥ {_n(b)}" if n in MARGINS else f"{n} ≤ {_n(b)}" for n, b in spec.constraints) or "none"
    return [
        ("controller", spec.controller
         + (" with " + ", ".join(f"{k} = {v}" for k, v in spec.fixed) if spec.fixed else "")),
        ("searched", ranges),
        ("design plants", ", ".join(p.label for p in spec.design) + f" (the controller built on {spec.design[0].label})"),
        ("verification plants", ", ".join(p.label for p in spec.verify) or "none"),
        ("scenarios", ", ".join(Path(s).stem if s.endswith(".toml") else s for s in spec.scenarios)),
        ("design grid", ", ".join(f"{k} = {list(v)}" for k, v in spec.grid) or "none"),
        ("uncertainty", "none" if u is None else f"{u.samples} samples ({u.design}, seed {u.seed}) of "
         + ", ".join(p.label for p in u.parameters)),
        ("objective", ", ".join(spec.objective.label(n) for n in spec.objective.names)
         + f" over the design cases, minimised; stick–slip at ssi ≥ {spec.verdict.ssi:g}"),
        ("constraints", bounds + (" (margins: linearised loop at each design plant, scenario and grid point)"
                                  if any(n in MARGINS for n, _ in spec.constraints) else "")),
        ("optimiser", f"optuna {spec.optimiser.method}, {spec.optimiser.trials} trials in batches of "
                      f"{spec.optimiser.batch}, seed {spec.optimiser.seed}"),
    ]


def _comparison(spec: TuneSpec, frame, default, chosen) -> tuple[list[str], list[list]]:
    columns = ["", *[r.key for r in spec.search], *[spec.objective.label(n) for n in spec.objective.names],
               *[c for c in frame.columns if c.endswith("(worst)") or c.endswith("(least)")], "feasible"]
    rows = []
    for label, evaluation, params in (("default", default, {}),
                                      (f"tuned (trial {chosen['trial']})" if chosen else "tuned", chosen and chosen["evaluation"],
                                       chosen["params"] if chosen else {})):
        if not evaluation or evaluation.values is None:
            rows.append([label] + ["–"] * (len(columns) - 1))
            continue
        d = evaluation.details
        rows.append([label, *[_n(params.get(r.key)) if params else "rule" for r in spec.search],
                     *[_n(v) for v in evaluation.values], *[_n(d.get(c)) for c in columns[1 + len(spec.search)
                                                                                       + len(spec.objective.names):-1]],
                     "yes" if evaluation.feasible else "no"])
    return columns, rows


def _verification_rows(verification) -> tuple[list[str], list[list]]:
    columns = ["plant", "controller", "cases", "stick–slip", "P(stick–slip) over the map", "95 % interval",
               "mean ssi", "failed"]
    rows = [[v["plant"], v["controller"], v["cases"], v["stick_slip"], _n(v["probability"], 3),
             f"[{_n(v['low'], 3)}, {_n(v['high'], 3)}]", _n(v["ssi_mean"], 3), v["failed"]] for v in verification]
    return columns, rows


def _top(spec: TuneSpec, frame) -> tuple[list[str], list[list]]:
    primary = spec.objective.label()
    done = frame[frame["feasible"]].sort_values([primary, "trial"]).head(_TOP) if len(frame) else frame
    columns = ["trial", *[r.key for r in spec.search], *[spec.objective.label(n) for n in spec.objective.names]]
    return columns, [[_n(row[c]) if isinstance(row[c], float) else row[c] for c in columns] for _, row in done.iterrows()]


def _md_table(columns, rows) -> list[str]:
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)] + \
           ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]


def _statements(frame, feasible: int, default, chosen) -> dict[str, list[str]]:
    """What the report says in words, by section (Markdown inline; the HTML renders the same text)."""
    failed = frame[frame["error"] != ""] if len(frame) else frame
    summary = [f"{len(frame)} trials, {feasible} meeting every constraint, {len(failed)} failed"
               + (f" (first: {failed.iloc[0]['error']})" if len(failed) else "") + "."]
    if default is not None and default.error:
        summary.append(f"The default tuning failed on the design plants: {default.error}")
    comparison = []
    if chosen is not None and not chosen["evaluation"].feasible:
        comparison.append("**No trial met every constraint**; the tuned settings are those of the least total violation.")
    comparison.append("Tuned settings: `tuned.toml`; every trial: `history.csv`.")
    if feasible:
        best = [f"The {min(_TOP, feasible)} best of the {feasible} meeting every constraint; every trial in history.csv."]
    else:
        best = ["No trial met every constraint, so none is ranked here; every trial in history.csv."]
    return {"summary": summary, "comparison": comparison, "best": best}


def _paragraphs(texts: list[str]) -> list[str]:
    """Markdown lines: each text, then a blank line."""
    return [line for text in texts for line in (text, "")]


def _raised_lines(raised: dict[str, int], cases: int) -> list[str]:
    """The warnings section's lines: each distinct warning of the design cases, with how many raised it."""
    return [f"{count} of the {cases} design cases: {message}" for message, count in raised.items()]


def write_report(out: Path, spec: TuneSpec, frame, default, chosen, figures: dict, verification, command: str,
                 raised: dict[str, int], cases: int) -> Path:
    """Write ``OUT/report.md`` and ``OUT/report.html``; returns the HTML's path. ``raised``: each distinct warning
    of the trials' ``cases`` design cases, with how many raised it (:mod:`workbench.study.case_warnings`)."""
    out = Path(out)
    warned = _raised_lines(raised, cases)
    feasible = int(frame["feasible"].sum()) if len(frame) else 0
    said = _statements(frame, feasible, default, chosen)
    lines = [f"# Tuning: {spec.name}", "", spec.description, "", f"Command: `{command}`", ""]
    lines += [f"- **{k}**: {v}" for k, v in _setup(spec)] + [""]
    lines += _paragraphs(said["summary"])
    lines += ["## Default and tuned on the design plants", ""] + _md_table(*_comparison(spec, frame, default, chosen))
    lines += [""] + _paragraphs(said["comparison"])
    if verification:
        lines += ["## Verification over the map", "",
                  "The default and the tuned controller (both built on the first design plant) on every plant, over "
                  "the verification map and uncertainty samples: `verification/report.html`.", ""]
        lines += _md_table(*_verification_rows(verification)) + [""]
    lines += ["## Best trials", ""] + _paragraphs(said["best"])
    lines += (_md_table(*_top(spec, frame)) + [""]) if feasible else []
    lines += [f"![{_TITLES[name]}]({Path(path).name})" for name, path in figures.items()]
    if warned:
        lines += ["", "## Warnings", "", "Raised while the design cases ran (each case's metrics.json in "
                  "`cases/` keeps its own):", ""] + [f"- {line}" for line in warned]
    (out / "report.md").write_text("\n".join(lines) + "\n")

    body = [f"<h1>Tuning: {H.inline(spec.name)}</h1>", f"<p>{H.inline(spec.description)}</p>",
            f"<p>Command: <code>{H.inline(command)}</code></p>",
            "<ul>" + "".join(f"<li><b>{k}</b>: {H.inline(v)}</li>" for k, v in _setup(spec)) + "</ul>",
            *[f"<p>{H.inline(text)}</p>" for text in said["summary"]],
            "<h2>Default and tuned on the design plants</h2>",
            H.table("comparison", *_comparison(spec, frame, default, chosen)),
            *[f"<p>{H.inline(text)}</p>" for text in said["comparison"]]]
    if verification:
        body += ["<h2>Verification over the map</h2>",
                 "<p>Both controllers on every plant over the map: <a href='verification/report.html'>the "
                 "verification study's report</a> (its probability maps and cases).</p>",
                 H.table("verification", *_verification_rows(verification))]
    body += ["<h2>Best trials</h2>", *[f"<p>{H.inline(text)}</p>" for text in said["best"]]]
    body += [H.table("best", *_top(spec, frame))] if feasible else []
    body += [H.figure(_TITLES[name], f"fig-{name}", path) for name, path in figures.items()]
    if warned:
        body += ["<h2>Warnings</h2>", "<ul>" + "".join(f"<li>{H.inline(line)}</li>" for line in warned) + "</ul>"]
    path = out / "report.html"
    path.write_text(H.page(f"Tuning: {spec.name}", body))
    return path
