"""Where the real-time iteration and IPOPT reach different local minima of the NMPC's problem.

    python studies/nmpc_minima.py --plant rom16 --scenario phase2-stick-slip --draws 0 3 7 [--tolerance 1e-12]
        [--mu-init 0.1] [--out reports/nmpc_minima]

Runs the converged scheme (2-DOF prediction model, IPOPT at ``--tolerance``) on draws of
``studies/nmpc_quality.py``'s ensembles (the WOB within ±1e-6 of the scenario's; draw ``k`` is that study's run
``k``, computed as its runner computes it, on one BLAS thread) and, at every sample whose warm start is the
previous sample's solution, runs the iteration (each globalisation) from that same warm start, estimate,
set-point, last command and disturbance. The iteration and IPOPT then solve the same NLP from the same point.
Where their first moves end more than :data:`APART` of T_n apart, they reached different stationary points; the
table counts those samples and which of the two has the lower objective (the NLP's, :meth:`RealTimeIteration.merit`),
and gives the run's stick fraction (the study's window) and its longest interval without a stick onset
(stick–slip interrupted), with the samples where the two parted in the 2 s before it began. At every parting
the iteration is also run from IPOPT's point (which it leaves where that is a stationary point of the same
NLP; the table gives the largest move) and from four other starts (:func:`other_starts`: every command held at the last one,
the shifted plan reflected about it, ramps up and down at the rate limit); the table counts the partings where
one of them reaches IPOPT's point and where the lowest objective of all five starts is still apart from it.
At every sample IPOPT itself is also run again from its own warm start with another first barrier parameter
(``--mu-init``, ``controller.ipopt_mu_init``; default IPOPT's own 0.1 against the scheme's 1e-3); the table
counts the samples where it parts from IPOPT's point, and the iteration's partings where it reaches that point:
which minimum IPOPT takes at a sample depends on that start too.

This explains item 2 of issue 14 in phase 2: the closed loops' statistics there depend on which of several local
minima a solver takes at a few samples of a run, not on how far it converges.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from controllers import build_controller
from controllers.rti import GLOBALIZATIONS, RealTimeIteration
from workbench import study
from workbench.analysis.metrics import stick_fraction
from workbench.cli import output_folder
from workbench.sim.loop import simulate
from workbench.sim.scenarios import with_reference_speed
from workbench.study.plan import plant_of, scenario_of
from workbench.threads import one_blas_thread

sys.path.insert(0, str(Path(__file__).parent))
import nmpc_quality  # noqa: E402 - the quality study's draws, next to this script

#: First moves further apart than this fraction of T_n are different stationary points. In seven phase-2 runs
#: (2026-12-18) the others agreed within 1.4e-4 T_n with full steps, and the partings listed were 1.1e-3 to 1.23 T_n
#: (up to 1.23: at opposite rate limits).
APART = 1e-3
#: How long before an interruption of stick–slip a parting is listed [s]: the prediction horizon.
BEFORE = 2.0
#: IPOPT's first barrier parameter for the replay at the partings: IPOPT's own default (the scheme's is 1e-3).
MU_INIT = 0.1


class Recorder:
    """The converged NMPC in the loop (its interface, :class:`controllers.base.TorqueController`), keeping what
    each solve started from: (x̂, r, last command [N·m], disturbance [N·m], warm-start plan or None, plan or None),
    and in ``warm_starts`` IPOPT's (variables, multipliers of the bounds, of the constraints) or None."""

    def __init__(self, nmpc):
        self.nmpc, self.samples = nmpc, []
        for name in ("name", "dt", "drive_dt", "commands_torque", "reads_truth", "torque_limit", "assumed_drive"):
            setattr(self, name, getattr(nmpc, name))
        self.previous: np.ndarray | None = None
        self.warm_starts: list = []

    def reset(self) -> None:
        self.nmpc.reset()
        self.samples, self.previous, self.warm_starts = [], None, []

    def config(self) -> dict:
        return self.nmpc.config()

    def step(self, t: float, y: dict, r: float) -> tuple[float, dict]:
        c = self.nmpc
        u_last = c.applied
        # the solve starts from the previous solution shifted one interval when that solve succeeded
        start = None if self.previous is None else np.concatenate([self.previous[1:], self.previous[-1:]])
        self.warm_starts.append((c.w0.copy(), c.lam_x0.copy(), c.lam_g0.copy()) if c.warm else None)
        u, info = c.step(t, y, r)
        solved = bool(info["success"]) and info["source"] == "nmpc"
        plan = c.plan.copy() if solved else None
        self.samples.append((c.estimator.x.copy(), r, u_last, float(c.estimator.disturbance), start, plan))
        self.previous = plan
        return u, info


def other_starts(start: np.ndarray, u_last: float, limits: np.ndarray) -> dict:
    """{name: plan [N·m]}: starts for the iteration other than the shifted previous plan ``start``, from the last
    command ``u_last`` [N·m] and the iteration's ``limits`` (torque min and max [N·m], largest move per sample
    [N·m]): ``hold`` (every command u_last), ``mirror`` (``start`` reflected about u_last), ``up`` and ``down``
    (ramps at the largest move, held at the torque limit)."""
    steps = limits[2] * np.arange(1, len(start) + 1)
    return {"hold": np.full(len(start), u_last), "mirror": 2.0 * u_last - start,
            "up": np.minimum(u_last + steps, limits[1]), "down": np.maximum(u_last - steps, limits[0])}


def cases_of(plant: str, scenario: str, draws: list[int], tolerance: float, out: Path) -> dict:
    """{draw: recipe} of the quality study's converged runs ``draws`` of the 2-DOF-designed NMPC on ``plant``
    (its study file written into ``out``)."""
    samples = nmpc_quality.ENSEMBLE_SAMPLES
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{scenario}-{samples}-{tolerance:g}.toml"
    path.write_text(nmpc_quality.study_text("converged", scenario, samples, tolerance))
    runs = {dict(c.grid)["sample"]: c.recipe for c in study.plan(study.load(path))
            if c.design == "two-dof" and c.plant == plant}
    if not runs:
        raise ValueError(f"--plant: {plant!r} is not a plant the 2-DOF-designed NMPC runs on in {path}")
    return {d: runs[d] for d in draws}


def record(recipe: dict, duration: float | None = None) -> tuple:
    """Run ``recipe`` (for ``duration`` [s], default the study's) as the study's runner does: (its result, the
    NMPC, the :class:`Recorder` with every sample's start)."""
    scenario = scenario_of(recipe["scenario"], recipe["scenario_overrides"])
    plant = plant_of(recipe["plant"], scenario.phase, recipe["plant_overrides"])
    design = plant_of(recipe["design"], scenario.phase, recipe["plant_overrides"])
    scenario = with_reference_speed(plant, scenario)
    nmpc = build_controller(recipe["controller"], plant, scenario, recipe["settings"], design)
    recorder = Recorder(nmpc)
    with one_blas_thread():  # as the study's runner: the same numbers as its run
        result = simulate(plant, scenario, recorder, duration=duration or recipe["duration"])
    return result, nmpc, recorder


def from_starts(rti: RealTimeIteration, sample: tuple) -> dict:
    """{start: plan [N·m] or None where a QP failed}: the iteration ``rti`` on a :class:`Recorder` ``sample``
    from the shifted previous plan (``shifted``) and from each of :func:`other_starts`."""
    x, r, u_last, d, start, _ = sample
    ends = {}
    for name, guess in {"shifted": start, **other_starts(start, u_last, rti.limits)}.items():
        rti.reset()
        rti.plan = guess
        ends[name] = rti.step(x, r, u_last, d, {})
    return ends


def ipopt_from(nmpc, solver, sample: tuple, warm: tuple) -> np.ndarray | None:
    """The plan [N·m] of ``solver`` (:meth:`controllers.nmpc.Nmpc.nlp_solver`) on the NLP of a :class:`Recorder`
    ``sample`` from its IPOPT warm start ``warm`` (:meth:`controllers.nmpc.Nmpc.solve_from`, as the loop's solve
    starts); None where it does not succeed."""
    x, r, u_last, d, _, _ = sample
    sol = nmpc.solve_from(solver, x, r, u_last, d, *warm)
    return nmpc._unpack(np.array(sol["x"]).ravel())[1] if solver.stats().get("success", False) else None


def census(recipe: dict, duration: float | None = None, mu_init: float = MU_INIT) -> dict:
    """Run ``recipe`` (:func:`record`) and replay its samples with the iteration:
    per globalisation the samples compared, the partings (sample, |ΔU_0|/T_n, the iteration's and IPOPT's
    objective, the :func:`other_starts` that reach IPOPT's point, whether the start of lowest objective is apart,
    whether IPOPT from its own warm start at first barrier parameter ``mu_init`` reaches its point),
    the largest |ΔU_0|/T_n at the other samples (``within``); under ``barrier`` the samples where IPOPT itself at
    ``mu_init`` parts from its point and under ``barrier_failed`` those where it fails, of the same samples; and
    the run's stick fraction and longest gap between stick onsets [s] with its start [s]."""
    result, nmpc, recorder = record(recipe, duration)
    onsets = result.stick_onsets()
    gaps = np.diff(np.concatenate([onsets, [result.t[-1]]])) if len(onsets) else np.array([result.t[-1]])
    longest = int(np.argmax(gaps))
    answer = {"stick_fraction": stick_fraction(result, recipe["window"]), "onsets": len(onsets),
              "gap": float(gaps[longest]), "gap_start": float(onsets[longest]) if len(onsets) else 0.0, "dt": nmpc.dt}
    tn = nmpc.torque_scale
    barrier = nmpc.nlp_solver(ipopt_mu_init=mu_init)
    replayed = {k: ipopt_from(nmpc, barrier, sample, recorder.warm_starts[k])
                for k, sample in enumerate(recorder.samples) if sample[4] is not None and sample[5] is not None}
    answer["barrier"] = [k for k, U in replayed.items()
                         if U is not None and abs(U[0] - recorder.samples[k][5][0]) > APART * tn]
    answer["barrier_failed"] = [k for k, U in replayed.items() if U is None]
    for globalization in GLOBALIZATIONS:
        rti = RealTimeIteration(nmpc.model, nmpc.n, {**nmpc.settings, "rti_globalization": globalization}, tn)
        compared, partings, within = 0, [], 0.0
        for k, sample in enumerate(recorder.samples):
            x, r, u_last, d, start, plan = sample
            if start is None or plan is None:
                continue
            rti.reset()
            rti.plan = start
            found = rti.step(x, r, u_last, d, {})
            compared += 1
            if found is not None and abs(found[0] - plan[0]) <= APART * tn:
                within = max(within, abs(found[0] - plan[0]) / tn)
                continue
            ends = from_starts(rti, sample)
            rti.reset()
            rti.plan = plan
            fixed = rti.step(x, r, u_last, d, {})  # from IPOPT's point: a stationary point of the same NLP stays
            again = replayed[k]
            merits = {name: rti.merit(x, r, u_last, d, U) for name, U in ends.items() if U is not None}
            lowest = min(merits, key=merits.get) if merits else None
            partings.append({"sample": k, "apart": np.inf if found is None else abs(found[0] - plan[0]) / tn,
                             "iteration": merits.get("shifted", np.nan), "ipopt": rti.merit(x, r, u_last, d, plan),
                             "reached": [name for name, U in ends.items() if name != "shifted" and U is not None
                                         and abs(U[0] - plan[0]) <= APART * tn],
                             "lowest_apart": lowest is None or abs(ends[lowest][0] - plan[0]) > APART * tn,
                             "barrier_reached": again is not None and abs(again[0] - plan[0]) <= APART * tn,
                             "moves": (np.nan if found is None else (found[0] - u_last) / tn, (plan[0] - u_last) / tn),
                             "ipopt_moved": np.inf if fixed is None else float(np.max(np.abs(fixed - plan))) / tn})
        answer[globalization] = {"compared": compared, "partings": partings, "within": within}
    return answer


def table(rows: dict, mu_init: float = MU_INIT) -> str:
    """Markdown: one line per (draw, globalisation); ``mu_init`` the first barrier parameter of the census's replay."""
    lines = ["| draw | stick fraction | longest gap between stick onsets [s] (from) | iteration | samples compared "
             "| others within [T_n] | partings | iteration lower | IPOPT lower | another start reaches IPOPT's "
             "| lowest of five starts apart | IPOPT's points moved by the iteration, largest [T_n] "
             f"| IPOPT at first barrier parameter {mu_init:g}: samples where it parts from IPOPT (fails) "
             "| …at the iteration's partings, reaches IPOPT's point "
             "| partings in the 2 s before the gap (t [s], ΔU_0/T_n, first move (U_0 − last)/T_n: iteration / IPOPT, "
             "objective: iteration / IPOPT, IPOPT's point reached from) |",
             "|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for draw, a in rows.items():
        for g in GLOBALIZATIONS:
            p = a[g]["partings"]
            near = [f"{q['sample'] * a['dt']:.2f}, {q['apart']:.3g}, {q['moves'][0]:+.3f} / {q['moves'][1]:+.3f}, "
                    f"{q['iteration']:.1f} / {q['ipopt']:.1f}, {'/'.join(q['reached']) or 'no other start'}"
                    for q in p if a["gap_start"] - BEFORE <= q["sample"] * a["dt"] <= a["gap_start"]]
            gap = f"{a['gap']:.1f} ({a['gap_start']:.1f})" if a["onsets"] else "no stick onset"
            lines.append(f"| {draw} | {a['stick_fraction']:.4f} | {gap} | {g} | "
                         f"{a[g]['compared']} | {a[g]['within']:.1e} | {len(p)} | "
                         f"{sum(q['iteration'] < q['ipopt'] for q in p)} | {sum(q['iteration'] > q['ipopt'] for q in p)} | "
                         f"{sum(bool(q['reached']) for q in p)} | {sum(q['lowest_apart'] for q in p)} | "
                         f"{max((q['ipopt_moved'] for q in p), default=0.0):.1e} | "
                         f"{len(a['barrier'])} ({len(a['barrier_failed'])}) | {sum(q['barrier_reached'] for q in p)} | "
                         f"{'; '.join(near) or '–'} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="reports/nmpc_minima", type=output_folder)
    parser.add_argument("--plant", default="rom16")
    parser.add_argument("--scenario", default="phase2-stick-slip")
    parser.add_argument("--draws", type=int, nargs="+", default=[0], choices=range(nmpc_quality.ENSEMBLE_SAMPLES),
                        metavar="K", help=f"runs of the quality study's ensembles (0 to {nmpc_quality.ENSEMBLE_SAMPLES - 1})")
    parser.add_argument("--tolerance", type=float, default=1e-12, help="IPOPT's tolerance (controller.nlp_tolerance)")
    parser.add_argument("--mu-init", type=float, default=MU_INIT, metavar="MU",
                        help=f"IPOPT's first barrier parameter for the replay at the partings (default {MU_INIT:g})")
    args = parser.parse_args()
    if not args.mu_init > 0:
        parser.error(f"--mu-init {args.mu_init:g}: expected > 0")
    out = Path(args.out)
    try:
        recipes = cases_of(args.plant, args.scenario, args.draws, args.tolerance, out)
    except ValueError as error:
        parser.error(str(error))
    rows = {d: census(recipe, mu_init=args.mu_init) for d, recipe in recipes.items()}
    text = (f"# Local minima: the iteration against IPOPT {args.tolerance:g} from the same warm start\n\n"
            f"2-DOF prediction model on {args.plant}, {args.scenario}.\n\n" + table(rows, args.mu_init))
    path = out / f"{args.plant}-{args.scenario}.md"
    path.write_text(text)
    print(text, end="")
    print(f"table in {path}")


if __name__ == "__main__":
    main()
