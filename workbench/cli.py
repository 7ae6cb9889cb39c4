"""The ``workbench`` command line."""

from __future__ import annotations

import argparse
import contextlib
import functools
import math
import os
import sys
import tempfile
import warnings
from pathlib import Path

from controllers import CONTROLLERS
from plants import PLANTS
from plants.validation import AfterRunWarning, ConfigError, one_line, whole_multiple
from workbench.errors import SimulationError
from workbench.overrides import parse_assignments, settings_file_overrides
from workbench.sim.scenarios import RECORD_INTERVAL, SCENARIOS, SIMULATION_STEP
from workbench.threads import one_blas_thread

__all__ = ["main", "command_help", "output_folder", "HELP_WIDTH"]

#: Columns of the help texts :func:`command_help` returns (the documentation's CLI reference).
HELP_WIDTH = 88


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def output_folder(text: str) -> str:
    """``--out``: a folder, or a path whose nearest existing part is one, that a file can be created in —
    checked before anything runs, so that no computed result is lost at the end (nothing is created here). An
    ``argparse`` type: the commands' and the study scripts' ``--out``."""
    path = Path(text)
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        where = f"{text} is a file" if existing == path else f"{text}: {existing} is a file"
        raise argparse.ArgumentTypeError(f"{where}; expected a folder, or a path to create one at")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{text}: cannot create a file in {existing} ({exc.strerror}); expected a "
                                         "folder this user can write in") from None
    return text


def _cmd_list(args) -> int:
    sections = (
        ("plants", {**{n: f.description for n, f in PLANTS.items()},
                    "rom": "balanced truncation of rom.of (default multi-dof) to rom.order states or rom.tolerance"}),
        ("scenarios", {n: s.description for n, s in SCENARIOS.items()}),
        ("controllers", CONTROLLERS),
    )
    for title, entries in sections:
        width = max(map(len, entries)) + 2
        print(f"{title}:")
        for name, text in entries.items():
            print(f"  {name:<{width}}{text}")
    return 0


def _names(values, option: str = "--plant", form: str = "NAME[,NAME...]") -> list[str]:
    """Comma-separated items, from one string or from a repeated option's list of them; an empty one (``a,,b``,
    a trailing comma) is refused, naming ``option`` and the ``form`` expected, not skipped."""
    texts = [values] if isinstance(values, str) else list(values or [])
    items = [n.strip() for text in texts for n in text.split(",")]
    if "" in items:
        raise ConfigError(f"{option} {','.join(texts)!r}: an empty item between commas; expected {form}")
    return items


def _times(text: str | None) -> tuple[float, ...]:
    """``--profiles 10,20.5``: times [s]."""
    times = []
    for item in _names(text, "--profiles", "T1,T2,... [s]"):
        try:
            times.append(float(item))
        except ValueError:
            raise ConfigError(f"--profiles {text}: {item!r} is not a time in seconds; expected e.g. 10,20,30") from None
    return tuple(times)


def _overrides(args) -> dict:
    """The ``--set-file`` settings (if given), then the ``--set`` overrides on top."""
    given = settings_file_overrides(args.set_file, args.controller) if args.set_file else {}
    return {**given, **parse_assignments(args.set)}


def _steps(args) -> tuple[float, float]:
    """The simulation step and the record interval [s] of ``--dt`` and ``--record-interval`` (their defaults where
    left out), checked with ``--duration`` at the edge and named as typed: each > 0, the record interval a whole
    multiple of the step, the duration of the record interval."""
    dt = SIMULATION_STEP if args.dt is None else args.dt
    interval = RECORD_INTERVAL if args.record_interval is None else args.record_interval
    for name, value in (("--dt", dt), ("--record-interval", interval), ("--duration", args.duration)):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise ConfigError(f"{name} {value:g}: expected a finite number of seconds > 0")
    dt_name = f"--dt {dt:g} s" + (" (the default)" if args.dt is None else "")
    interval_name = f"--record-interval {interval:g} s" + (" (the default)" if args.record_interval is None else "")
    if not whole_multiple(interval, dt):
        raise ConfigError(f"{interval_name}: expected a whole multiple of {dt_name} (each record is a step's end)")
    if args.duration is not None and not whole_multiple(args.duration, interval):
        raise ConfigError(f"--duration {args.duration:g} s: expected a whole multiple of {interval_name}: the run "
                          "is recorded to its end, and a remainder would be simulated and not recorded")
    return dt, interval


def _cmd_simulate(args) -> int:
    from workbench.analysis.verdict import verdict
    from workbench.runs import simulate_and_write

    def written(name, result, metrics) -> None:  # each plant's lines as soon as its files are on disk
        summary = ", ".join(f"{k}={v:.4g}" for k, v in metrics.items())
        scenario = result.config["scenario"]
        if scenario["omega_d_source"] != "given":
            print(f"{name}: omega_d = {scenario['omega_d']:.6g} rad/s, {scenario['omega_d_source']}")
        simulated = result.config["simulation"]
        if "interrupted_of" in simulated and simulated["duration"] < simulated["interrupted_of"]:
            print(f"{name}: interrupted at t = {simulated['duration']:g} s of {simulated['interrupted_of']:g} s; "
                  "the run so far is written and measured")
        elif "interrupted_of" in simulated:
            print(f"{name}: interrupted during the compiled loop, which runs whole: the whole run "
                  f"({simulated['duration']:g} s) is written and measured; the command stops here")
        print(f"{name}: {summary}")
        print(f"{name}: verdict {verdict(metrics)} (the whole rig at the default thresholds, docs/metrics.md)")
        print(f"{name}: written to {Path(args.out) / name}/", flush=True)

    dt, interval = _steps(args)
    simulate_and_write(
        _names(args.plant), args.scenario, _overrides(args), Path(args.out),
        plant_files=args.plant_file or [], scenario_file=args.scenario_file, controller=args.controller,
        dt=dt, record_interval=interval, duration=args.duration, plots=not args.no_plots,
        profiles=_times(args.profiles), on_written=written,
    )
    print(f"results in {args.out}/")
    return 0


#: The scenario keys of a run in time, which an analysis at the operating point does not use.
RUN_KEYS = ("duration", "setpoint_filter", "setpoint_ramp")


def _unused(overrides: dict, keys, command: str, why: str) -> None:
    """Refuse the ``--set`` keys among ``keys`` that ``command`` does not use (``why`` says what it does use)."""
    if given := [k for k in overrides if k in keys]:
        raise ConfigError(f"--set {given[0]}: `workbench {command}` does not use it ({why}); expected it left out")


def _one_plant(args, command: str):
    """The one plant of ``linear``/``reduce`` (``command``) and the scenario, if one was given."""
    from plants.sources import plant_sources
    from workbench.runs import resolve, route_overrides
    from workbench.sim.scenarios import SCENARIO_KEYS

    names, files = _names(args.plant), args.plant_file or []
    if len(names) + len(files) != 1:
        raise ConfigError("expected exactly one plant: --plant NAME or --plant-file FILE")
    overrides = parse_assignments(args.set)
    if command == "reduce":
        _unused(overrides, SCENARIO_KEYS, command, "it reduces the plant's linear part, which no scenario key "
                                                   "changes; the scenario gives only the drilling phase")
    else:
        _unused(overrides, RUN_KEYS, command, "it analyses the steady sliding states at the operating point: "
                                              "omega_d, wob, torque, on_bottom")
    if args.scenario is None and args.scenario_file is None:
        source = plant_sources(names, files)[0]
        scenario_over, (over,) = route_overrides(overrides, [source], None)
        if scenario_over:
            raise ConfigError(f"--set {next(iter(scenario_over))}: a scenario key, but no scenario was given")
        return None, source.build(None, over)
    scenario, built = resolve(names, args.scenario, overrides, files, args.scenario_file)
    return scenario, next(iter(built.values()))


def _cmd_linear(args) -> int:
    import json

    from workbench.analysis.linear import linear_report

    scenario, plant = _one_plant(args, "linear")
    report = linear_report(plant, scenario, args.modes)
    if args.json:
        print(json.dumps(report))
        return 0
    print(f"plant {report['plant']}")
    print("natural frequencies [Hz]: " + ", ".join(f"{f:.4f}" for f in report["natural_frequencies_hz"]))
    if report["wave_speed"] is not None:
        per_section = isinstance(report["wave_speed"], list)
        where = " (sections from the top)" if per_section else ""
        for key, label in (("wave_speed", "wave speed [m/s]"), ("impedance", "impedance [N·m·s/rad]")):
            values = report[key] if per_section else [report[key]]
            print(f"{label}{where}: " + ", ".join(f"{v:.5g}" for v in values))
    if report["equilibria"] is not None:
        print(f"steady sliding states at {scenario.name} (wob {scenario.wob:g} N):")
        for e in report["equilibria"]:
            worst = max(e["eigenvalues"], key=lambda z: z[0])
            print(f"  omega_bit = {e['omega_bit']:.6g} rad/s, friction slope {e['friction_slope']:.4g} N·m·s/rad, "
                  f"{'stable' if e['stable'] else 'UNSTABLE'} (rightmost pole {worst[0]:.4g} {worst[1]:+.4g}j)")
        if not report["equilibria"]:
            print("  none")
    hsv = report["hankel_singular_values"]
    if hsv is not None:
        shown = f"first 10 of {len(hsv)}" if len(hsv) > 10 else f"all {len(hsv)}"
        print(f"Hankel singular values (per unit, {shown}): " + ", ".join(f"{s:.4g}" for s in hsv[:10]))
    for note in report["notes"]:
        print(f"note: {note}")
    return 0


def _cmd_reduce(args) -> int:
    from plants.rom import reduce_plant, steady_gain_note
    from workbench.analysis.reduction import reduction_report, write_reduction

    if (args.order is None) == (args.tolerance is None):
        raise ConfigError("expected exactly one of --order R or --tolerance TOL")
    _, full = _one_plant(args, "reduce")
    rom = reduce_plant(full, args.order, args.tolerance, args.channels, keys=("--order", "--tolerance"))
    report = reduction_report(rom)
    write_reduction(rom, report, Path(args.out))
    hsv = report["hankel_singular_values"]
    shown = hsv[: report["order"] + 2]
    print(f"{report['plant']}: {report['full_order']} states -> {report['order']}")
    print("Hankel singular values (per unit" + ("" if len(shown) == len(hsv) else f"; the first {len(shown)} of "
          f"{len(hsv)}, all in reduction.json") + "): " + ", ".join(f"{s:.4g}" for s in shown))
    print(f"a-priori bound 2·sum(sigma_i>r) = {report['error_bound_per_unit']:.4g}; measured per-unit H-inf error "
          f"{report['error_hinf_per_unit']:.4g} (of ||G|| = {report['hinf_norm_per_unit']:.4g})")
    for channel, c in report["channels"].items():
        print(f"  {channel}: H-inf error {c['hinf_error']:.4g} ({100 * c['relative']:.3g} % of {c['hinf_norm']:.4g}); "
              f"steady gain {c['steady_gain_rom']:.4g} against {c['steady_gain_full']:.4g} "
              f"({c['steady_error_per_unit']:.2g} per unit)")
    note = steady_gain_note(rom, "--channels torque, rom.channels = torque in a run")
    if note is not None:
        warnings.warn(f"{note}; check it in simulation", AfterRunWarning, stacklevel=2)
    print(f"written: {args.out}/reduction.json, hankel_singular_values.png, bode.png")
    return 0


def _operating_point(args, what: str):
    """(plant, scenario at its reference speed, controller settings, drive limits) of a command on exactly one
    plant at one scenario (``stability``, ``export-nmpc``); ``what`` says what the scenario is for."""
    from workbench.runs import resolve, split_controller_settings, split_drive_limits
    from workbench.sim.scenarios import with_reference_speed

    names, files = _names(args.plant), args.plant_file or []
    if len(names) + len(files) != 1:
        raise ConfigError("expected exactly one plant: --plant NAME or --plant-file FILE")
    if args.scenario is None and args.scenario_file is None:
        raise ConfigError(f"expected --scenario NAME or --scenario-file FILE ({what})")
    settings, overrides = split_controller_settings(_overrides(args))
    _unused(overrides, RUN_KEYS, args.command, "it linearises the loop at the operating point: omega_d, wob, torque, "
                                               "on_bottom")
    if args.command == "export-nmpc" and (drive := [k for k in overrides if k.startswith("drive.")]):
        raise ConfigError(f"--set {drive[0]}: the NMPC takes the drive's limits as its own settings; expected "
                          f"--set controller.{drive[0][len('drive.'):]}=...")
    limits, overrides = split_drive_limits(overrides)
    scenario, built = resolve(names, args.scenario, overrides, files, args.scenario_file)
    plant = next(iter(built.values()))
    return plant, with_reference_speed(plant, scenario), settings, limits


def _cmd_stability(args) -> int:
    import json

    from controllers import build_controller
    from workbench.analysis.stability import stability_report

    if args.controller == "open-loop":
        raise ConfigError("--controller open-loop: the open loop has no feedback; see `workbench linear` for its equilibria")
    plant, scenario, settings, limits = _operating_point(args, "the operating point")
    report = stability_report(plant, scenario, build_controller(args.controller, plant, scenario, settings), limits)
    if args.json:
        print(json.dumps(report))
        return 0
    gains = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in report["controller"].items()
                      if k != "name")
    print(f"{args.controller} on {report['plant']} at {scenario.name} (omega_D = {scenario.omega_d:g} rad/s, "
          f"friction slope {report['friction_slope'] + 0.0:.4g} N·m·s/rad)")  # + 0.0: off bottom -0.0 prints 0
    print(f"  gains: {gains}")
    verdict = "STABLE" if report["stable"] else "UNSTABLE"
    print(f"  {verdict}: spectral radius {report['spectral_radius']:.6f} (sample period {report['controller']['dt']} s)")
    if report["least_damping_ratio"] is not None:
        print(f"  least damped mode: {report['least_damped_mode_hz']:.4g} Hz, damping ratio {report['least_damping_ratio']:.4g}")
    modes = report["torsional_modes"]
    shown = f"the first 8 of {len(modes)}, all in --json" if len(modes) > 8 else f"all {len(modes)}"
    print(f"  torsional modes (Hz, damping ratio), least damped first ({shown}): " + ", ".join(
        f"{m['frequency_hz']:.3g} ({m['damping_ratio']:.3g})" for m in modes[:8]))
    if report["modes_above_nyquist"]:
        aliased = report["modes_aliased"]
        print(f"  {report['modes_above_nyquist']} of the plant's modes lie above the {report['nyquist_hz']:.4g} Hz Nyquist "
              "frequency of the sample period; shown at their own frequencies"
              + (f", except {aliased} that the loop moves or that crowd z = 0 (shown at their aliases)" if aliased else ""))
    gm, pm, down = report["gain_margin"], report["phase_margin"], report["gain_margin_down"]
    print(f"  speed loop (broken at the torque command): gain margin {'inf' if gm is None else f'{gm:.3g}'}, "
          f"phase margin {'none (|L| < 1)' if pm is None else f'{pm:.3g} deg'}"
          + ("" if down is None else f", gain reduction margin {down:.3g} (stable only above that gain)"))
    return 0


def _plant_arguments(parser, many: bool) -> None:
    parser.add_argument("--plant", action="append",
                        help="plant name" + (", or several separated by commas; may be repeated" if many else "")
                        + " (see `workbench list`; rom: a reduced model, --set rom.order=R)")
    parser.add_argument("--plant-file", action="append", metavar="FILE",
                        help="a plant file (TOML)" + ("; may be repeated" if many else ""))
    parser.add_argument("--scenario", help="scenario name (see `workbench list`)")
    parser.add_argument("--scenario-file", metavar="FILE", help="a scenario file (TOML)")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override a scenario, plant, controller.*, drive.* or measurement.* parameter; "
                             "may be repeated (an unknown key lists the valid ones)")


def _check_jobs(args) -> None:
    """``--jobs`` (local processes, >= 1) or ``--scheduler`` (a Dask cluster, which runs as many cases at once as
    its workers have threads), not both."""
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs {args.jobs}: expected a number of processes >= 1")
    if args.jobs is not None and args.scheduler:
        raise ConfigError(f"--jobs {args.jobs} and --scheduler {args.scheduler}: expected one of them (a Dask cluster "
                          "runs as many cases at once as its workers have threads)")


def _cmd_study_run(args) -> int:
    from workbench import study

    _check_jobs(args)
    spec = study.load(args.file)
    counts = study.run(spec, args.out, jobs=args.jobs, scheduler=args.scheduler, force=args.force,
                       command="workbench study run " + " ".join(args.raw))
    stale = f" (of them {counts['stale']} recomputed: computed by other code)" if counts["stale"] else ""
    warned = f", {counts['warned']} of those run with warnings (below)" if counts["warned"] else ""
    print(f"{counts['planned']} cases: {counts['ok']} run, {counts['failed']} failed, {counts['skipped']} already done"
          f"{stale}{warned}")
    print(f"report: {counts['report']}")
    return 0


def _cmd_study_report(args) -> int:
    from workbench import study

    if not (Path(args.dir) / "run.json").is_file():
        raise ConfigError(f"{args.dir}: not a study output directory (no run.json)")
    print(f"report: {study.report(args.dir)}")
    return 0


def _cmd_export_nmpc(args) -> int:
    from controllers.nmpc_export import export_nmpc
    from controllers.nmpc_setup import build_nmpc

    args.controller = "nmpc"  # (what --set-file must hold)
    plant, scenario, settings, _ = _operating_point(args, "the operating point the NMPC is built for")
    nmpc = build_nmpc(plant, scenario, settings)
    manifest = export_nmpc(nmpc, Path(args.out), scenario.omega_d)
    print(f"nmpc for {plant.name} at {scenario.name}: {manifest['states']} states, {manifest['intervals']} intervals, "
          f"{manifest['rows']} QP rows (prediction model {nmpc.description['model_used']})")
    print(f"C sources in {args.out}/: " + ", ".join(sorted(manifest["sources"])) + ", Makefile, include/daqp, lib/")
    print(f"build: make -C {args.out}   (libnmpc.so; API in {args.out}/nmpc.h; `make example`: a C program using it)")
    return 0


def _cmd_tune(args) -> int:
    from workbench import tune

    _check_jobs(args)
    spec = tune.load(args.file)
    if args.trials is not None:
        if args.trials < 1:
            raise ConfigError(f"--trials {args.trials}: expected a number of trials >= 1")
        spec = tune.with_trials(spec, args.trials)
    history = tune.run(spec, args.out, jobs=args.jobs, scheduler=args.scheduler, verify=not args.no_verify,
                       command="workbench tune " + " ".join(args.raw[1:]))
    feasible = int(history["feasible"].sum())
    print(f"{len(history)} trials, {feasible} meeting every constraint")
    tuned = Path(args.out) / "tuned.toml"
    print(f"tuned settings: {tuned}" if tuned.is_file() else "no trial completed: no tuned settings")
    print(f"report: {Path(args.out) / 'report.html'}")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="workbench", description="Stick-slip control-design workbench")
    from workbench.provenance import workbench_version

    parser.add_argument("--version", action="version", version=f"%(prog)s {workbench_version()}",
                        help="print the workbench's version and exit")
    parser.add_argument("--debug", action="store_true", default=False,
                        help="show the Python traceback of an internal error")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the Python traceback of an internal error")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    def command(name, help_text, func, parent=sub, numerical=True):
        p = parent.add_parser(name, help=help_text, description=help_text, parents=[common])
        p.set_defaults(func=func, numerical=numerical)  # (numerical: runs inside one_blas_thread, see main)
        return p

    command("list", "plants, scenarios and controllers", _cmd_list, numerical=False)
    sim = command("simulate", "simulate plants under a scenario", _cmd_simulate)
    _plant_arguments(sim, many=True)
    sim.add_argument("--controller", default="open-loop", choices=list(CONTROLLERS), metavar="NAME",
                     help="top-drive controller, one of: " + ", ".join(CONTROLLERS) + " (default open-loop)")
    sim.add_argument("--duration", type=float,
                     help="simulated time [s], a multiple of --record-interval (default: the scenario's)")
    sim.add_argument("--dt", type=float, help=f"simulation step [s] (default {SIMULATION_STEP:g})")
    sim.add_argument("--record-interval", type=float,
                     help="sampling interval of the written signals [s], a multiple of --dt "
                          f"(default {RECORD_INTERVAL:g})")
    sim.add_argument("--out", required=True, type=output_folder, help="output directory")
    sim.add_argument("--no-plots", action="store_true", help="write the signals and metrics only, no figures")
    sim.add_argument("--profiles", metavar="T1,T2,...",
                     help="times [s] at which to keep speed and torque along the string (distributed plants): "
                          "profiles.csv and profiles.png")
    lin = command("linear", "torsional modes, steady sliding states and their stability, Hankel singular values",
                  _cmd_linear)
    _plant_arguments(lin, many=False)
    lin.add_argument("--modes", type=int, default=5, help="how many natural frequencies (default 5)")
    lin.add_argument("--json", action="store_true", help="one JSON object on standard output")
    stab = command("stability", "closed-loop poles, damping and margins at a steady sliding state", _cmd_stability)
    _plant_arguments(stab, many=False)
    stab.add_argument("--controller", required=True, choices=list(CONTROLLERS), metavar="NAME",
                      help="controller, one of: " + ", ".join(c for c in CONTROLLERS if c != "open-loop"))
    stab.add_argument("--json", action="store_true", help="one JSON object on standard output")
    for p in (sim, stab):
        p.add_argument("--set-file", metavar="FILE",
                       help="controller settings from a [controller] table (the tuned.toml of `workbench tune`); "
                            "--set overrides them")
    st = sub.add_parser("study", help="run a study file (cases in parallel) and write its report",
                        description="run a study file (cases in parallel) and write its report", parents=[common])
    st_sub = st.add_subparsers(dest="study_command", required=True, parser_class=_Parser, metavar="COMMAND")
    st_run = command("run", "run the study's missing cases into --out, then write the report", _cmd_study_run,
                     st_sub)
    st_run.add_argument("file", help="study file (TOML)")
    st_run.add_argument("--out", required=True, type=output_folder, help="output directory")
    st_run.add_argument("--jobs", type=int, default=None, help="local processes (default: the number of cores)")
    st_run.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    st_run.add_argument("--force", action="store_true",
                        help="recompute every case, also those already done with the current code")
    st_rep = command("report", "(re)write the report of a study directory from its results", _cmd_study_report,
                     st_sub)
    st_rep.add_argument("dir", help="the study's output directory (the --out of `study run`)")
    ex = command("export-nmpc", "write the NMPC's per-sample computation (estimator and real-time iteration) as C "
                                "sources with a Makefile", _cmd_export_nmpc)
    _plant_arguments(ex, many=False)
    ex.add_argument("--set-file", metavar="FILE", help="NMPC settings from a [controller] table; --set overrides them")
    ex.add_argument("--out", required=True, type=output_folder, help="output directory (C sources, Makefile, DAQP's headers and library)")
    tn = command("tune", "search a controller's settings on design plants over uncertain conditions, then verify "
                         "them on plants the search never saw", _cmd_tune)
    tn.add_argument("file", help="tuning file (TOML; format in docs/guide/tuning.md)")
    tn.add_argument("--out", required=True, type=output_folder, help="output directory (rerun with the same one to continue a killed run)")
    tn.add_argument("--jobs", type=int, default=None, help="local processes (default: the number of cores)")
    tn.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    tn.add_argument("--trials", type=int, default=None, help="trials in all (default: the file's optimiser.trials)")
    tn.add_argument("--no-verify", action="store_true", help="skip the verification study")
    red = command("reduce", "balanced truncation of a plant's linear part", _cmd_reduce)
    _plant_arguments(red, many=False)
    red.add_argument("--order", type=int, help="states of the reduced model")
    red.add_argument("--tolerance", type=float, help="bound 2·sum(sigma_i>r) relative to ||G||_inf (per unit)")
    red.add_argument("--channels", choices=("command", "torque"), default="command",  # plants.rom.CHANNELS
                     help="what is balanced: the plant's own command (default), or the torque command with the "
                          "drive's current loop closed (the ROM the NMPC predicts with; rom.channels)")
    red.add_argument("--out", required=True, type=output_folder, help="output directory (reduction.json and figures)")
    return parser


def command_help(width: int = HELP_WIDTH) -> dict[str, str]:
    """Every command's ``--help`` text, keyed by the command line that prints it (``"workbench study run"``).

    ``width`` is the terminal width in columns the texts are wrapped to, as argparse wraps them when
    ``COLUMNS=width``; the documentation's CLI reference is generated from this, so it cannot drift.
    """
    previous = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        texts: dict[str, str] = {}

        def walk(parser: argparse.ArgumentParser) -> None:
            texts[parser.prog] = parser.format_help()
            for action in parser._actions:  # noqa: SLF001 - argparse keeps its subcommands here
                if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
                    for child in action.choices.values():
                        walk(child)

        walk(_parser())
        return texts
    finally:
        if previous is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = previous


_OWN_PACKAGES = ("controllers", "plants", "workbench")


def _one_line_warning(message, category, filename, lineno, file=None, line=None, *, held: list) -> None:
    """The workbench's own warnings (a slow prediction model: controllers.nmpc_setup.SlowModelWarning) as one
    line, an :class:`~plants.validation.AfterRunWarning` kept in ``held`` for after the command; any other as
    Python prints it."""
    if issubclass(category, AfterRunWarning):
        held.append(f"workbench: warning: {message}")
    elif category.__module__.split(".")[0] in _OWN_PACKAGES:
        print(f"workbench: warning: {message}", file=sys.stderr)
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 done, 1 failed, 2 bad input)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = _parser().parse_args(argv)
    except SystemExit as done:  # --help, --version (0) and usage errors (2, one line already printed)
        return int(done.code or 0)
    args.raw = argv[2:] if argv[:2] == ["study", "run"] else argv
    command = args.command + (f" {args.study_command}" if args.command == "study" else "")
    held: list[str] = []  # AfterRunWarning lines: printed once the command has run, none after a refusal
    try:
        # A numerical command's linear algebra on one BLAS thread, as a study's cases run theirs: the same digits
        # (`list` does none, and answers without loading the numerical stack that finding every BLAS loads).
        with warnings.catch_warnings(), (one_blas_thread() if args.numerical else contextlib.nullcontext()):
            warnings.showwarning = functools.partial(_one_line_warning, held=held)
            return args.func(args)
    except ConfigError as exc:
        print(f"workbench: error: {exc}", file=sys.stderr)
        held.clear()
        return 2
    except SimulationError as exc:
        print(f"workbench: simulation failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"workbench: {command} interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of standard output went away (`workbench list | head -1`)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing left to flush at exit
        return 141
    except Exception as exc:  # noqa: BLE001 - anything unexpected is one line, the traceback on --debug
        if args.debug:
            raise
        message = one_line(exc)
        print(f"workbench: internal error in {command}: {type(exc).__name__}: {message} "
              "(rerun with --debug for the traceback)", file=sys.stderr)
        return 1
    finally:
        for line in held:
            print(line, file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
