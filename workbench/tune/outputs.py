"""What a tuning run writes: the history, the tuned settings as TOML, the trade-off and history figures, the
verification study (default and tuned controller on the design and verification plants over the map) and the
report tying them together.

``OUT/tuned.toml`` is a ``[controller]`` table (the controller's name and every setting it was run with), which
``--set-file`` of ``simulate`` and ``stability`` reads and a study file's ``[[controllers]]`` entry takes as
``tuned = "PATH"``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from workbench.sim.scenarios import setting_of
from workbench.study.spec import PlantEntry
from workbench.tune.search import pareto
from workbench.tune.spec import TuneSpec

__all__ = ["history_frame", "write_history", "tuned_toml", "history_figure", "pareto_figure", "verification_toml",
           "toml_value", "map_probabilities", "map_figure"]


def toml_value(value) -> str:
    """``value`` (str, bool, int, float, list, dict) as a TOML value (a dict as an inline table)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{value!r} has no TOML form here (expected a finite number)")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise ValueError(f"{value!r}: no TOML form")


def _atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f"{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def history_frame(history: list[dict], spec: TuneSpec):
    """The search history as a pandas DataFrame: one row per trial, its settings, objectives (``worst(ssi)``…),
    constraint values, ``feasible``, ``error`` and ``cases``."""
    import pandas as pd

    rows = []
    for h in history:
        e = h["evaluation"]
        rows.append({"trial": h["trial"], **h["params"], **e.details, "feasible": e.feasible, "error": e.error})
    return pd.DataFrame(rows)


def write_history(out: Path, history: list[dict], spec: TuneSpec) -> None:
    """``OUT/history.csv`` (atomically: an interrupted run leaves the previous batch's whole file)."""
    _atomic(Path(out) / "history.csv", history_frame(history, spec).to_csv(index=False))


def tuned_toml(spec: TuneSpec, settings: dict, comment: list[str]) -> str:
    """The ``[controller]`` table of the tuned controller: its name, the fixed and the tuned settings."""
    lines = [f"# {c}" for c in comment] + ["[controller]", f"name = {toml_value(spec.controller)}"]
    lines += [f"{k} = {toml_value(v)}" for k, v in sorted({**dict(spec.fixed), **settings}.items())]
    return "\n".join(lines) + "\n"


def history_figure(history: list[dict], spec: TuneSpec, default, path: Path) -> Path:
    """The primary objective of each trial (feasible ●, infeasible ×), the best feasible so far, the default's."""
    from workbench.plotting import new_figure

    fig, ax = new_figure(figsize=(7.5, 4.0))
    done = [h for h in history if h["evaluation"].values is not None and math.isfinite(h["evaluation"].values[0])]
    for feasible, marker, name in ((True, "o", "meets the constraints"), (False, "x", "violates a constraint")):
        pts = [(h["trial"], h["evaluation"].values[0]) for h in done if h["evaluation"].feasible == feasible]
        if pts:
            ax.plot(*zip(*pts), marker, ls="none", color="tab:blue" if feasible else "tab:red", label=name, ms=5)
    best, running = math.inf, []
    for h in history:
        if h["evaluation"].feasible:
            best = min(best, h["evaluation"].values[0])
        running.append(best)
    ax.step([h["trial"] for h in history], running, where="post", color="k", lw=1.2, label="best so far")
    if default is not None and default.values is not None:
        ax.axhline(default.values[0], color="tab:green", ls="--", label="default tuning")
    ax.set(xlabel="trial", ylabel=spec.objective.label(), title=f"{spec.name}: {len(history)} trials"
           + _not_shown(history, done))
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _not_shown(history: list[dict], shown: list[dict]) -> str:
    failed = sum(h["evaluation"].values is None for h in history)
    infinite = len(history) - failed - len(shown)
    parts = [f"{failed} failed"] * bool(failed) + [f"{infinite} infinite"] * bool(infinite)
    return f" ({', '.join(parts)}: not shown)" if parts else ""


def pareto_figure(history: list[dict], spec: TuneSpec, default, chosen: dict | None, path: Path) -> Path:
    """The primary objective against each weighed one: every completed trial, the feasible Pareto front, the
    chosen trial and the default tuning."""
    from workbench.plotting import new_figure

    others = spec.objective.names[1:]
    fig, axes = new_figure(1, len(others), figsize=(6.0 * len(others), 4.5), squeeze=False)
    front = {h["trial"] for h in pareto(history)}
    done = [h for h in history if h["evaluation"].values is not None and all(map(math.isfinite, h["evaluation"].values))]
    for j, (ax, name) in enumerate(zip(axes[0], others), start=1):
        for group, style in ((lambda h: not h["evaluation"].feasible, dict(marker="x", color="tab:red", label="violates a constraint")),
                             (lambda h: h["evaluation"].feasible and h["trial"] not in front, dict(marker="o", color="tab:blue", alpha=0.5, label="feasible")),
                             (lambda h: h["trial"] in front, dict(marker="o", color="k", label="Pareto front"))):
            pts = [(h["evaluation"].values[j], h["evaluation"].values[0]) for h in done if group(h)]
            if pts:
                ax.plot(*zip(*sorted(pts)), ls="-" if style["label"] == "Pareto front" else "none", **style)
        if default is not None and default.values is not None:
            ax.plot(default.values[j], default.values[0], "*", ms=14, color="tab:green", label="default tuning")
        if chosen is not None:
            ax.plot(chosen["evaluation"].values[j], chosen["evaluation"].values[0], "D", ms=9, mfc="none",
                    mec="tab:orange", mew=2, label=f"chosen (trial {chosen['trial']})")
        ax.set(xlabel=spec.objective.label(name), ylabel=spec.objective.label(),
               title="trade-off on the design plants" + _not_shown(history, done))
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        else:  # (no trial completed and the default tuning failed: an empty plot would look like a broken one)
            ax.text(0.5, 0.5, "no trial completed and the default tuning failed:\nnothing to show",
                    transform=ax.transAxes, ha="center", va="center")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _plant_table(p: PlantEntry) -> list[str]:
    lines = ["[[plants]]"]
    lines.append(f"file = {toml_value(p.name)}" if p.kind == "file" else f"name = {toml_value(p.name)}")
    lines.append(f"label = {toml_value(p.label)}")
    if p.overrides:
        lines.append(f"set = {toml_value(dict(p.overrides))}")
    if p.dt is not None:
        lines.append(f"dt = {toml_value(p.dt)}")
    return lines


def verification_toml(spec: TuneSpec, settings: dict) -> str:
    """A study file: the default and the tuned controller (both built on the first design plant) on every design
    and verification plant, in the tuning's scenarios, over the verification map (default: the design grid) with
    the design uncertainty (its keys that set what a map axis sets left out; ``verification.samples`` samples)."""
    name = spec.controller
    grid = spec.map_grid or spec.grid
    lines = [f"name = {toml_value(spec.name + '-verification')}",
             f"description = {toml_value(f'The default and the tuned {name} of {spec.name} on its design and verification plants.')}",
             f"duration = {toml_value(spec.duration)}", f"window = {toml_value(spec.window)}",
             f"scenarios = {toml_value(list(spec.scenarios))}",
             f"reference = {toml_value((spec.verify or spec.design)[0].label)}", ""]
    for p in (*spec.design, *spec.verify):
        lines += _plant_table(p) + [""]
    for label, chosen in ((f"{name}-default", dict(spec.fixed)), (f"{name}-tuned", {**dict(spec.fixed), **settings})):
        lines += ["[[controllers]]", f"name = {toml_value(name)}", f"label = {toml_value(label)}",
                  f"design = {toml_value(spec.design[0].label)}"]
        lines += [f"set = {toml_value(dict(sorted(chosen.items())))}", ""] if chosen else [""]
    if grid:
        lines += ["[grid]"] + [f"{toml_value(k)} = {toml_value(list(v))}" for k, v in grid] + [""]
    u = spec.uncertainty
    axes = {setting_of(k) for k, _ in grid}
    kept = [p for p in u.parameters if setting_of(p.key) not in axes] if u is not None else []
    if kept:
        lines += ["[uncertainty]", f"samples = {spec.map_samples or u.samples}", f"seed = {u.seed}",
                  f"design = {toml_value(u.design)}", "", "[uncertainty.parameters]"]
        lines += [f"{toml_value(p.key)} = {toml_value({'distribution': p.distribution, **dict(p.values)})}" for p in kept]
        lines.append("")
    lines += ["[verdict]"] + [f"{k} = {toml_value(v)}" for k, v in vars(spec.verdict).items()]
    return "\n".join(lines) + "\n"


def map_figure(frame, spec: TuneSpec, plant: str, path: Path) -> Path | None:
    """P(stick–slip) at each point of a two-key verification map on ``plant``: a row per scenario, the default
    and the tuned controller side by side, each point's fraction of its samples written in its cell. None (no
    figure) unless the map has exactly two keys."""
    from workbench.plotting import new_figure

    grid = spec.map_grid or spec.grid
    if len(grid) != 2:
        return None
    (ykey, yvalues), (xkey, xvalues) = grid
    rows = frame[(frame["plant"] == plant) & (frame["status"] == "ok")]
    scenarios = list(dict.fromkeys(rows["scenario"]))
    controllers = [f"{spec.controller}-default", f"{spec.controller}-tuned"]
    fig, axes = new_figure(len(scenarios), 2, figsize=(10.0, 4.0 * len(scenarios)), squeeze=False)
    fig.set_layout_engine("constrained")
    for i, scenario in enumerate(scenarios):
        for j, controller in enumerate(controllers):
            ax, cases = axes[i][j], rows[(rows["scenario"] == scenario) & (rows["controller"] == controller)]
            p = np.full((len(yvalues), len(xvalues)), np.nan)
            for a, y in enumerate(yvalues):
                for b, x in enumerate(xvalues):
                    at = cases[(cases[f"grid.{ykey}"] == y) & (cases[f"grid.{xkey}"] == x)]
                    if len(at):
                        p[a, b] = float(np.mean(at["ssi"] >= spec.verdict.ssi))
                        ax.text(b, a, f"{p[a, b]:.2f}", ha="center", va="center", fontsize=8,
                                color="white" if p[a, b] > 0.6 else "black")
            image = ax.imshow(p, origin="lower", vmin=0.0, vmax=1.0, cmap="Reds", aspect="auto")
            ax.title.set_fontsize(10)
            ax.set(xticks=range(len(xvalues)), xticklabels=[f"{v:g}" for v in xvalues], yticks=range(len(yvalues)),
                   yticklabels=[f"{v:g}" for v in yvalues], xlabel=xkey, ylabel=ykey,
                   title=f"{controller}\n{scenario}: P = {np.nanmean(p):.2f} over the map")
    fig.colorbar(image, ax=axes, label=f"P(stick–slip): ssi ≥ {spec.verdict.ssi:g} over the samples")
    fig.suptitle(f"{spec.name} on {plant}")
    fig.savefig(path, dpi=110)
    return path


def map_probabilities(frame, threshold: float) -> list[dict]:
    """Per plant and controller of a verification study's cases (``frame``, :func:`workbench.study.reporting.collect`):
    the cases, how many stick–slip (ssi >= ``threshold``), that probability over the whole map with its 95 %
    Wilson interval, and how many failed."""
    from workbench.study.uncertainty import stick_slip_probability

    rows = []
    for (plant, controller), group in frame.groupby(["plant", "controller"], sort=False):
        ssi = group["ssi"].where(group["status"] == "ok")  # a failed case: NaN, counted as missing
        p = stick_slip_probability(ssi, threshold)
        rows.append({"plant": plant, "controller": controller, "cases": p["samples"], "failed": p["missing"],
                     "stick_slip": p["stick_slip"], "probability": p["probability"], "low": p["low"],
                     "high": p["high"], "ssi_mean": float(ssi.mean()) if p["missing"] < p["samples"] else math.nan})
    return rows

