"""The real-time iteration against the converged scheme on every NMPC case of ``studies/fidelity.toml``.

    python studies/nmpc_quality.py --out reports/nmpc_quality [--jobs 2] [--globalization trust-region]
        [--ensemble 32] [--case DESIGN/PLANT/SCENARIO ... [--mu-init MU] [--rti-start held]]
        [--stop-after single|screening]

Writes two copies of the fidelity study's plants and scenarios with its NMPC controllers only, one with
``controller.scheme = converged`` and one with ``rti`` (each controller's other settings at their
defaults; ``--globalization`` sets the iteration's ``controller.rti_globalization``, whose runs then go to
``OUT/rti-<it>`` and ``OUT/screen-<it>`` and whose table to ``OUT/nmpc_quality-<it>.md``, the converged runs
shared), runs both into ``OUT/converged`` and ``OUT/rti`` (resumable, as any study) and writes
``OUT/nmpc_quality.md``: for every case the two schemes' ``ssi``, ``stick_fraction`` and
``tracking_rms``, their steady-state failures, and whether they agree within the bounds of issue 14 —
ssi within 0.02, stick fraction within 0.01, tracking RMS within 10 % (or both below
:data:`TRACKING_FLOOR`) — and have the same verdict (ssi >= 0.15).

Some of these closed loops stick–slip chaotically: a change of the weight on bit by a millionth moves
their stick fraction by more than the bound, so one run of each scheme cannot show whether the two
agree. The script finds those cases and judges them by ensembles:

1. **Screening.** Each case is run with the iteration :data:`SCREEN_SAMPLES` more times, the WOB drawn
   (scrambled Sobol) within ±:data:`PERTURBATION` of its value (``[uncertainty]``, into ``OUT/screen``).
   A case whose metrics, over those runs and the nominal one, spread over at least
   :data:`SENSITIVE` of a bound is *sensitive*.
2. **Ensembles.** Each sensitive case is run ``--ensemble`` (default :data:`ENSEMBLE_SAMPLES`) times with each
   scheme on the same WOB draws (the iteration's extending its screening in ``OUT/screen``;
   ``OUT/ensemble-converged``), and the
   two ensembles' means are compared (:func:`judge`): within a bound is *shown* when the 95 % confidence
   interval of the mean difference lies inside it, *outside* when the interval lies beyond it, and *not
   resolved* otherwise — the ensembles are then too small to tell. The two ensembles ran the same draws, so
   the interval is that of the mean of the draw-by-draw differences (:func:`scipy.stats.ttest_rel`; common
   random numbers: what the WOB's millionth does to both schemes alike cancels); ensembles of other draws
   are compared by Welch's interval (:func:`scipy.stats.ttest_ind`). The verdicts compare the ensembles'
   mean ssi with 0.15.
3. **The reference converged further.** Each sensitive case is run ``--ensemble`` more times with
   the converged scheme at IPOPT :data:`REFERENCE_TOLERANCE` (``controller.nlp_tolerance``; into
   ``OUT/ensemble-converged-1e-12``) on the same draws, and judged against the default converged ensemble
   by the same bounds: how far the reference's own solver error moves these closed loops' statistics; and
   the iteration's ensembles against those.

``--case DESIGN/PLANT/SCENARIO`` (repeatable; e.g. ``two-dof/rom16/phase2-stick-slip``) runs the third stage's
last comparison alone for those cases: their ensembles with the iteration and with the reference at
:data:`REFERENCE_TOLERANCE`, in the same folders as a full run's (either reuses the other's runs), without the
single runs, the screening or the default reference; its table goes to ``OUT/nmpc_quality-cases.md``.
With ``--mu-init MU`` it also runs those cases' reference with IPOPT's first barrier parameter
``controller.ipopt_mu_init = MU`` (default 1e-3; IPOPT's own is 0.1) into ``OUT/ensemble-converged-1e-12-muMU``
and compares it with the reference and with the iteration: where the NLP has several local minima, which one
IPOPT reaches at a sample can depend on that start, and this measures how far that moves the reference itself.
With ``--rti-start held`` it also runs those cases with the iteration started every sample from the last command
held (``controller.rti_start = held``, no warm start) into ``OUT/screen-start-held`` and compares it with the
iteration and with the reference: how far the iteration's own start moves its closed loop.

``--stop-after single`` runs the single runs alone (one run of each scheme on every case), ``--stop-after
screening`` those and the screening; their tables go to ``OUT/nmpc_quality-single.md`` or
``OUT/nmpc_quality-screening.md`` (a later full run in the same folder reuses the runs).

Every run is a case of a study: interrupted, the script resumes where it stopped. The Sobol draws of a larger
ensemble begin with those of a smaller one, so ``--ensemble 32`` after a run at 16 reuses its runs (and the
study's runner those whose code is unchanged) and adds 16 draws to each ensemble.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import tempfile
import tomllib
from pathlib import Path

import numpy as np
from scipy import stats

from controllers.nmpc import NMPC_DEFAULTS
from controllers.rti import GLOBALIZATIONS, STARTS
from workbench import study
from workbench.cli import output_folder
from workbench.sim.scenarios import get_scenario
from workbench.study.runner import run as run_cases

FIDELITY = Path(__file__).with_name("fidelity.toml")
SCHEMES = ("converged", "rti")
#: The stages a run may stop after (``--stop-after``): the single runs, or those and the screening.
STAGES = ("single", "screening")
#: Tracking RMS [rad/s] below which two runs count as tracking alike whatever their ratio: solver noise,
#: under 1e-5 of the smallest set-point (13 rad/s). The converged scheme on its own 2-DOF model tracks within
#: 5.5e-7–7.9e-6 rad/s, the iteration within 6.5e-9–7.1e-6 (measured 2026-12-17).
TRACKING_FLOOR = 1e-4
BOUNDS = {"ssi": 0.02, "stick_fraction": 0.01, "tracking_rms": 0.10}
METRICS = tuple(BOUNDS)
STICK_SLIP = 0.15
#: Relative half-width of the WOB band the screening and the ensembles draw from: far below what a rig
#: knows its WOB to (about 1 %), far above round-off.
PERTURBATION = 1e-6
#: Runs of each case with the iteration to screen it (a power of 2, for the Sobol design).
SCREEN_SAMPLES = 8
#: Runs of a sensitive case with each scheme by default (``--ensemble``; the screening's runs are the first of
#: the iteration's).
ENSEMBLE_SAMPLES = 16
#: IPOPT's tolerance for the reference's own ensembles on the sensitive cases (its default is 1e-8): how far the
#: converged scheme's closed loop moves when its solves are made tighter, against the same bounds. At 1e-10
#: the 200-DOF's phase-1 runs were still up to 0.019 in ssi from themselves at 1e-12 (4 draws), where the
#: iteration's agree with them within 3.0e-4 draw by draw (16 draws; measured 2026-12-18, the NMPC guide).
REFERENCE_TOLERANCE = 1e-12
#: The fraction of a bound the screening's spread must reach for a case to be judged by ensembles.
SENSITIVE = 0.5


#: The optional settings :func:`study_text` can set: its argument, the ``controller.`` setting and how a value
#: marks the study's name (which names the folders earlier runs are stored under).
OPTIONS = (("tolerance", "nlp_tolerance", "-{:g}"), ("globalization", "rti_globalization", "-{}"),
           ("mu_init", "ipopt_mu_init", "-mu{:g}"), ("rti_start", "rti_start", "-start-{}"))


def study_text(scheme: str, scenario: str | None = None, samples: int = 0, tolerance: float | None = None,
               globalization: str | None = None, mu_init: float | None = None, rti_start: str | None = None) -> str:
    """The fidelity study's plants and scenarios with its NMPC controllers, all at ``scheme`` (and, if given,
    ``controller.nlp_tolerance``, ``controller.rti_globalization``, ``controller.ipopt_mu_init`` and
    ``controller.rti_start``: :data:`OPTIONS`); with ``scenario`` and ``samples``, that scenario alone, its WOB
    drawn ``samples`` times within ±:data:`PERTURBATION`."""
    values = {"tolerance": tolerance, "globalization": globalization, "mu_init": mu_init, "rti_start": rti_start}
    given = [(setting, mark, values[argument]) for argument, setting, mark in OPTIONS if values[argument] is not None]
    text = FIDELITY.read_text()
    name = f"nmpc-quality-{scheme}" + "".join(mark.format(value) for _, mark, value in given)
    head = text.split("[[controllers]]")[0].replace('name = "fidelity"', f'name = "{name}"', 1)
    designs = [c.get("design") for c in tomllib.loads(text)["controllers"] if c["name"] == "nmpc"]
    extra = "".join(f', "{setting}" = {json.dumps(value)}' for setting, _, value in given)
    tables = [f'[[controllers]]\nname = "nmpc"\n' + (f'design = "{d}"\n' if d else "")
              + f'set = {{ "scheme" = "{scheme}"{extra} }}\n' for d in designs]
    if scenario is None:
        return head + "\n".join(tables)
    wob_kn = get_scenario(scenario).wob / 1e3
    head = re.sub(r"(?m)^scenarios = .*$", f'scenarios = ["{scenario}"]', head)
    band = f"low = {wob_kn * (1 - PERTURBATION)!r}, high = {wob_kn * (1 + PERTURBATION)!r}"
    return (head + "\n".join(tables) + f"\n[uncertainty]\nsamples = {samples}\nseed = 0\n\n"
            f'[uncertainty.parameters]\nwob_kN = {{ distribution = "uniform", {band} }}\n')


def agree(a: dict, b: dict) -> bool:
    """Whether two runs' metrics (or two ensembles' means) agree within :data:`BOUNDS`."""
    if not (a["ssi"] == b["ssi"] or abs(a["ssi"] - b["ssi"]) <= BOUNDS["ssi"]):
        return False
    if abs(a["stick_fraction"] - b["stick_fraction"]) > BOUNDS["stick_fraction"]:
        return False
    ta, tb = a["tracking_rms"], b["tracking_rms"]
    return max(ta, tb) < TRACKING_FLOOR or abs(ta - tb) <= BOUNDS["tracking_rms"] * ta


def spread(runs: list[dict]) -> dict:
    """Each metric's range over ``runs``, as a fraction of its bound (tracking RMS: of the bound times the
    runs' smallest tracking RMS, and 0 when all are below :data:`TRACKING_FLOOR`)."""
    out = {}
    for key in METRICS:
        values = np.array([r[key] for r in runs])
        width = values.max() - values.min()
        if key == "tracking_rms":
            out[key] = 0.0 if values.max() < TRACKING_FLOOR else width / (BOUNDS[key] * values.min())
        else:
            out[key] = width / BOUNDS[key]
    return out


def _rows(out: Path) -> dict:
    frame = study.collect(out)
    return {(r["design"], r["plant"], r["scenario"]): r for r in frame.to_dict("records")}


def _samples(out: Path) -> dict:
    """{(design, plant, scenario): [each sample's metrics, by sample number]} of the ensemble runs in ``out``."""
    groups: dict = {}
    if not (out / "cases").is_dir():
        return groups
    for r in sorted(study.collect(out).to_dict("records"), key=lambda r: r["grid.sample"]):
        groups.setdefault((r["design"], r["plant"], r["scenario"]), []).append(r)
    return groups


def table(converged: dict, rti: dict) -> str:
    """The Markdown table of the single runs' comparison, and the counts under it."""
    lines = ["| designed on | run on | scenario | ssi: converged / rti | stick fraction | tracking RMS [rad/s] "
             "| steady failures | within bounds |", "|---|---|---|---:|---:|---:|---:|:---:|"]
    within = same = 0
    for key in sorted(converged):
        a, b = converged[key], rti[key]
        ok, verdict = agree(a, b), (a["ssi"] >= STICK_SLIP) == (b["ssi"] >= STICK_SLIP)
        within, same = within + ok, same + verdict
        mark = "yes" if ok else "no (same verdict)" if verdict else "no (the verdict differs)"
        cells = " | ".join(f"{a[k]:.3f} / {b[k]:.3f}" for k in METRICS)
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {cells} | "
                     f"{a['nmpc_failures']:.0f} / {b['nmpc_failures']:.0f} | {mark} |")
    lines.append(f"\n{within} of {len(converged)} within the bounds; {same} of {len(converged)} with the same verdict.")
    return "\n".join(lines) + "\n"


def screen_table(rti: dict, screened: dict) -> tuple[str, list]:
    """The screening's table (each metric's spread as a fraction of its bound) and the sensitive cases."""
    lines = ["| designed on | run on | scenario | runs | ssi spread / bound | stick fraction | tracking RMS "
             "| sensitive |", "|---|---|---|---:|---:|---:|---:|:---:|"]
    sensitive = []
    for key in sorted(rti):
        runs = [rti[key], *screened[key]]
        s = spread(runs)
        hit = max(s.values()) >= SENSITIVE
        sensitive += [key] if hit else []
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {len(runs)} | "
                     + " | ".join(f"{s[k]:.3g}" for k in METRICS) + f" | {'yes' if hit else 'no'} |")
    lines.append(f"\n{len(sensitive)} of {len(rti)} sensitive (a spread of at least {SENSITIVE} of a bound).")
    return "\n".join(lines) + "\n", sensitive


def judge(x: np.ndarray, y: np.ndarray, bound: float, paired: bool = False) -> tuple[str, tuple[float, float]]:
    """Whether ensemble ``y``'s mean is within ``bound`` of ``x``'s: "shown" if the 95 % confidence interval of
    the difference lies inside ±bound, "outside" if it lies beyond, else "not resolved" (with where the mean
    difference is); and that interval. ``paired``: ``y[i]`` and ``x[i]`` ran the same draw, and the interval
    is that of the mean of ``y - x``; else Welch's."""
    width = np.ptp(y - x) if paired else max(np.ptp(x), np.ptp(y))
    if width == 0.0:  # no spread (e.g. no stick at all): the difference is exact
        low = high = float(y.mean() - x.mean())
    else:
        test = stats.ttest_rel(y, x) if paired else stats.ttest_ind(y, x, equal_var=False)
        ci = test.confidence_interval(0.95)
        low, high = float(ci.low), float(ci.high)
    if -bound <= low and high <= bound:
        return "shown", (low, high)
    if low > bound or high < -bound:
        return "outside", (low, high)
    inside = abs(y.mean() - x.mean()) <= bound
    return f"not resolved, mean {'inside' if inside else 'outside'}", (low, high)


def ensemble_table(converged: dict, rti: dict, names: tuple[str, str] = SCHEMES) -> str:
    """The ensembles' comparison (``rti`` against ``converged``, called ``names`` in the table): each metric's
    means and ranges, the difference of the means with its 95 % interval (paired by draw where the two ran the
    same WOB draws, :func:`same_draws`; else Welch's), and :func:`judge`'s answer; a case is within the bounds
    if every metric is shown within, outside if one is outside, else not resolved."""
    first, second = names
    lines = [f"| designed on | run on | scenario | runs | metric | {first}: mean (range) | {second}: mean (range) "
             f"| {second} − {first} [95 % CI] | within bound |", "|---|---|---|---:|---|---:|---:|---:|:---|"]
    counts = {"within the bounds": 0, "not resolved": 0, "outside": 0}
    same = 0
    for key in sorted(converged):
        a, b = converged[key], rti[key]
        paired = same_draws(a, b)
        answers = []
        for k in METRICS:
            x, y = np.array([r[k] for r in a]), np.array([r[k] for r in b])
            bound = BOUNDS[k] * (x.mean() if k == "tracking_rms" else 1.0)
            if k == "tracking_rms" and max(x.max(), y.max()) < TRACKING_FLOOR:
                answer, (low, high) = "shown", (y.mean() - x.mean(),) * 2
            else:
                answer, (low, high) = judge(x, y, bound, paired)
            answers.append(answer)
            lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {len(x)} {'=' if paired else '/'} {len(y)} | {k} | "
                         f"{x.mean():.4f} ({x.min():.4f}–{x.max():.4f}) | {y.mean():.4f} ({y.min():.4f}–{y.max():.4f}) | "
                         f"{y.mean() - x.mean():+.4f} [{low:+.4f}, {high:+.4f}] | {answer} (±{bound:.4g}) |")
        verdicts = [np.mean([r["ssi"] for r in runs]) >= STICK_SLIP for runs in (a, b)]
        same += verdicts[0] == verdicts[1]
        counts["within the bounds" if all(x == "shown" for x in answers)
               else "outside" if "outside" in answers else "not resolved"] += 1
    lines.append(f"\nOf {len(converged)} sensitive cases: " + ", ".join(f"{v} {k}" for k, v in counts.items())
                 + f"; {same} of {len(converged)} with the same verdict (ensemble mean ssi against {STICK_SLIP}). "
                 "Runs n = n: the same draws, the interval paired by draw; n / n: Welch's.")
    return "\n".join(lines) + "\n"


def same_draws(a: list[dict], b: list[dict]) -> bool:
    """Whether runs ``a`` and ``b`` are the same WOB draws in the same order (``grid.wob_kN``, exactly)."""
    wobs = [[r.get("grid.wob_kN") for r in runs] for runs in (a, b)]
    return len(a) == len(b) > 1 and None not in wobs[0] and wobs[0] == wobs[1]


def _ensembles(out: Path, scheme: str, keys: list, samples: int, jobs: int, **options) -> dict:
    """Run ``samples`` perturbed runs of each case in ``keys`` with ``scheme`` (and the :data:`OPTIONS` given, as
    :func:`study_text` takes them) into ``out``; their metrics."""
    out.mkdir(parents=True, exist_ok=True)
    for scenario in sorted({k[2] for k in keys}):
        path = out / f"{scenario}-{samples}.toml"
        path.write_text(study_text(scheme, scenario, samples, **options))
        spec = study.load(path)
        cases = [c for c in study.plan(spec) if (c.design, c.plant, c.scenario) in keys]
        run_cases(spec, out, jobs=jobs, cases=cases)
    groups = _samples(out)
    missing = [k for k in keys if len(groups.get(k, [])) < samples]
    failed = [k for k in keys for r in groups.get(k, [])[:samples] if r["status"] != "ok"]
    if missing or failed:
        raise SystemExit(f"{out}: runs missing or failed for {(missing + failed)[0]}: see {out}/cases")
    return {k: groups[k][:samples] for k in keys}


def case_keys(values: list[str], known: list[tuple]) -> list[tuple]:
    """The cases named by ``--case`` values ``DESIGN/PLANT/SCENARIO``, checked against ``known`` (the study's
    (design, plant, scenario) keys); a :class:`ValueError` naming the first that is not one of them."""
    keys = []
    for value in values:
        key = tuple(value.split("/"))
        if key not in known:
            parts = ("; ".join(f"{name} one of {', '.join(sorted({k[i] for k in known}))}"
                               for i, name in enumerate(("DESIGN", "PLANT", "SCENARIO"))))
            raise ValueError(f"--case {value!r}: expected a case of the study, DESIGN/PLANT/SCENARIO with {parts}")
        keys += [key] if key not in keys else []
    return keys


def _known_cases() -> list[tuple]:
    """The (design, plant, scenario) keys of the study's NMPC cases."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "rti.toml"
        path.write_text(study_text("rti"))
        return [(c.design, c.plant, c.scenario) for c in study.plan(study.load(path))]


def _write(path: Path, text: str) -> None:
    """Write the tables ``text`` to ``path``, print them and say where they are."""
    path.write_text(text)
    print(text, end="")
    print(f"table in {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="reports/nmpc_quality", type=output_folder)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--globalization", choices=GLOBALIZATIONS, default=NMPC_DEFAULTS["rti_globalization"],
                        help="the iteration's controller.rti_globalization (its runs in OUT/rti-<it> and "
                             "OUT/screen-<it> unless it is the default)")
    parser.add_argument("--ensemble", type=int, default=ENSEMBLE_SAMPLES, metavar="N",
                        help=f"runs of each sensitive case with each scheme: a power of 2 of at least "
                             f"{2 * SCREEN_SAMPLES} (default {ENSEMBLE_SAMPLES})")
    parser.add_argument("--case", action="append", default=[], metavar="DESIGN/PLANT/SCENARIO",
                        help="only this case (repeatable): its ensembles with the iteration and with the "
                             f"reference at IPOPT {REFERENCE_TOLERANCE:g}, compared")
    parser.add_argument("--mu-init", type=float, default=None, metavar="MU",
                        help="with --case: also the reference with IPOPT's first barrier parameter "
                             f"controller.ipopt_mu_init = MU (> 0; its default {NMPC_DEFAULTS['ipopt_mu_init']:g}), "
                             "against the reference and the iteration")
    parser.add_argument("--rti-start", choices=[s for s in STARTS if s != NMPC_DEFAULTS["rti_start"]], default=None,
                        help="with --case: also the iteration with controller.rti_start = START (its runs in "
                             "OUT/screen-start-START), against the iteration and the reference")
    parser.add_argument("--stop-after", choices=STAGES, default=None,
                        help="only the single runs (one of each scheme on every case), or those and the "
                             "screening, and their tables (OUT/nmpc_quality-STAGE.md)")
    args = parser.parse_args()
    if args.stop_after is not None and (args.case or args.ensemble != ENSEMBLE_SAMPLES):
        parser.error(f"--stop-after {args.stop_after}: expected without --case and --ensemble (it runs no ensemble)")
    if args.rti_start is not None and not args.case:
        parser.error(f"--rti-start {args.rti_start}: expected with --case")
    if args.mu_init is not None and not (args.case and args.mu_init > 0
                                         and args.mu_init != NMPC_DEFAULTS["ipopt_mu_init"]):
        parser.error(f"--mu-init {args.mu_init:g}: expected with --case a value > 0 other than the reference's "
                     f"{NMPC_DEFAULTS['ipopt_mu_init']:g}")
    if args.ensemble < 2 * SCREEN_SAMPLES or args.ensemble & (args.ensemble - 1):
        parser.error(f"--ensemble {args.ensemble}: expected a power of 2 of at least {2 * SCREEN_SAMPLES} "
                     f"(the Sobol design, extending the {SCREEN_SAMPLES} screening runs)")
    try:
        chosen = case_keys(args.case, _known_cases()) if args.case else []  # planning takes seconds
    except ValueError as error:
        parser.error(str(error))
    samples = args.ensemble
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # the iteration's runs and the table apart from the default's, with a globalisation other than the default
    glob = None if args.globalization == NMPC_DEFAULTS["rti_globalization"] else args.globalization
    tag = "" if glob is None else f"-{glob}"
    folder = {"converged": out / "converged", "rti": out / f"rti{tag}"}
    command = (f"python studies/nmpc_quality.py --out {args.out}" + ("" if glob is None else f" --globalization {glob}")
               + ("" if args.stop_after is None else f" --stop-after {args.stop_after}")
               + ("" if samples == ENSEMBLE_SAMPLES else f" --ensemble {samples}")
               + "".join(f" --case {'/'.join(k)}" for k in chosen)
               + ("" if args.mu_init is None else f" --mu-init {args.mu_init:g}")
               + ("" if args.rti_start is None else f" --rti-start {args.rti_start}"))
    screen = out / f"screen{tag}"
    reference = out / f"ensemble-converged-{REFERENCE_TOLERANCE:g}"
    tight_name = f"converged at {REFERENCE_TOLERANCE:g}"
    if chosen:
        tight = _ensembles(reference, "converged", chosen, samples, args.jobs, tolerance=REFERENCE_TOLERANCE)
        mine = _ensembles(screen, "rti", chosen, samples, args.jobs, globalization=glob)
        text = (f"# The real-time iteration against the reference at IPOPT {REFERENCE_TOLERANCE:g}\n\n"
                f"`{command}`: ensembles of {samples} runs of each scheme, the WOB within ±{PERTURBATION:g}.\n\n"
                + ensemble_table(tight, mine, (tight_name, "rti")))
        if args.mu_init is not None:
            mu_name = f"{tight_name}, mu_init {args.mu_init:g}"
            other = _ensembles(out / f"{reference.name}-mu{args.mu_init:g}", "converged", chosen, samples, args.jobs,
                               tolerance=REFERENCE_TOLERANCE, mu_init=args.mu_init)
            text += (f"\n## The reference with IPOPT's first barrier parameter {args.mu_init:g} (its default "
                     f"{NMPC_DEFAULTS['ipopt_mu_init']:g})\n\n" + ensemble_table(tight, other, (tight_name, mu_name))
                     + f"\n## The real-time iteration against the reference at mu_init {args.mu_init:g}\n\n"
                     + ensemble_table(other, mine, (mu_name, "rti")))
        if args.rti_start is not None:
            start_name = f"rti, start {args.rti_start}"
            started = _ensembles(out / f"{screen.name}-start-{args.rti_start}", "rti", chosen, samples, args.jobs,
                                 globalization=glob, rti_start=args.rti_start)
            text += (f"\n## The iteration started from the {args.rti_start} command (controller.rti_start; its "
                     f"default {NMPC_DEFAULTS['rti_start']})\n\n" + ensemble_table(mine, started, ("rti", start_name))
                     + f"\n## The iteration started from the {args.rti_start} command against the reference\n\n"
                     + ensemble_table(tight, started, (tight_name, start_name)))
        return _write(out / f"nmpc_quality-cases{tag}.md", text)
    results = {}
    for scheme in SCHEMES:
        path = folder[scheme].with_suffix(".toml")
        path.write_text(study_text(scheme, globalization=glob if scheme == "rti" else None))
        study.run(study.load(path), folder[scheme], jobs=args.jobs, command=command)
        results[scheme] = _rows(folder[scheme])
    if any(math.isnan(r["ssi"]) for rows in results.values() for r in rows.values()):
        raise SystemExit(f"a case failed: see {out}/*/report.md")
    tables = (f"# The real-time iteration against the converged scheme\n\nEvery NMPC case of {FIDELITY.name} "
              f"(`{command}`).\n\n## One run of each scheme "
              f"(converged / rti in each cell)\n\n{table(results['converged'], results['rti'])}\n")
    if args.stop_after == "single":
        return _write(out / f"nmpc_quality-single{tag}.md", tables)
    keys = sorted(results["rti"])
    screened = _ensembles(screen, "rti", keys, SCREEN_SAMPLES, args.jobs, globalization=glob)
    screening, sensitive = screen_table(results["rti"], screened)
    tables += (f"## Screening: {SCREEN_SAMPLES} more runs of the iteration, the WOB within ±{PERTURBATION:g}\n\n"
               f"{screening}")
    if args.stop_after == "screening":
        return _write(out / f"nmpc_quality-screening{tag}.md", tables)
    # the iteration's ensembles extend its screening runs (the same first draws), in the same folder
    ensembles = {"converged": _ensembles(out / "ensemble-converged", "converged", sensitive, samples, args.jobs),
                 "rti": _ensembles(screen, "rti", sensitive, samples, args.jobs, globalization=glob)}
    tight = _ensembles(reference, "converged", sensitive, samples, args.jobs, tolerance=REFERENCE_TOLERANCE)
    text = (f"{tables}\n## The sensitive cases by ensembles of {samples} runs of each scheme\n\n"
            + (ensemble_table(ensembles["converged"], ensembles["rti"]) if sensitive else "None.\n")
            + f"\n## The reference converged further: the converged scheme at IPOPT {REFERENCE_TOLERANCE:g} against its "
            f"default, on the same draws\n\n"
            + (ensemble_table(ensembles["converged"], tight, ("converged", tight_name)) if sensitive else "None.\n")
            + f"\n## The iteration against the reference at IPOPT {REFERENCE_TOLERANCE:g}\n\n"
            + (ensemble_table(tight, ensembles["rti"], (tight_name, "rti")) if sensitive else "None.\n"))
    _write(out / f"nmpc_quality{tag}.md", text)


if __name__ == "__main__":
    main()
