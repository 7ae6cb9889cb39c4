"""Building the ``nmpc`` controller from settings: the prediction model, validation, the fallback.

Settings (``--set controller.KEY=VALUE``; SI units):

- ``model``: the prediction model — by default the run's plant, or, for a plant of more than
  :data:`controllers.nmpc_setup.MAX_DEFAULT_MODEL_STATES` states, its balanced ROM of ``model_order`` states (default 16,
  balanced with the drive closed: the 200-DOF's 400 states would take an estimated 49-178 s a solve);
  ``plant`` (the run's plant itself, whatever its size: with the converged scheme a large one warns with
  the expected solve time, :func:`controllers.nmpc_setup.expected_solve_time`; the real-time iteration's
  time hardly grows with the model's order, 0.49 ms a sample (median) measured for the
  200-DOF's 400 states over 10 s of phase-2 stick–slip), a catalog name
  (``two-dof``, ...), ``rom`` (balanced truncation of ``model_of``, default
  ``multi-dof``, to ``model_order`` states, default 16, balanced with its drive
  closed — ``rom.channels = torque`` — since that is the system the NMPC predicts)
  or a plant file (.toml);
  built for the scenario's drilling phase. ``model_wob`` [N] and
  ``model_mu_static``, ``model_mu_coulomb``, ``model_stribeck_decay`` [s/rad]
  set its friction apart from the truth plant's (default: the scenario's WOB,
  the model plant's law); ``friction_smoothing`` ε [rad/s] the surrogate's width.
- ``dt`` [s] the sample period, ``horizon`` [s] (a multiple of dt, >= dt),
  ``drive_dt`` [s] the drive's current-loop period (divides dt).
- weights ``weight_bit`` (> 0), ``weight_rate`` (> 0), ``weight_td``, ``weight_floor`` (>= 0);
  ``speed_floor`` the soft lower bound on ω_b as a fraction of ω_ref, in [0, 1).
- limits ``torque_limit`` [N·m] (the drive's), ``torque_min`` <= ``torque_max``
  [N·m] (default ∓torque_limit), ``torque_rate_limit`` [N·m/s], ``voltage_limit``
  [V], ``current_time_constant`` [s]: the drive's (default
  :class:`plants.drive.DriveLimits`); the simulator refuses a run whose ``drive.*`` differ.
- ``scheme``: ``rti`` (default: real-time iterations, each a condensed QP with the friction linearised
  along the prediction, :mod:`controllers.rti`, solved by ``qp_solver``: one of
  :data:`controllers.rti.QP_SOLVERS`; another follows while one moves the plan by more than
  ``rti_tolerance``·T_s, up to ``rti_iterations`` a sample; ``rti_globalization``: ``none`` (default, every
  QP's plan taken whole) or ``trust-region`` (each step judged by the NLP's objective, :mod:`controllers.rti`;
  on every backend); ``rti_start``: ``shifted`` (default, each sample from the previous plan shifted, warm)
  or ``held`` (each sample from the last command held, cold; on every backend)) or ``converged`` (the NLP
  solved each sample by ``solver``,
  ipopt | sqp, up to ``max_iter`` (>= 0) iterations, to ``nlp_tolerance`` (> 0; default the solver's:
  IPOPT 1e-8, sqp 1e-6) and with IPOPT from the first barrier parameter ``ipopt_mu_init`` (> 0; default 1e-3,
  for a warm start; IPOPT's own default is 0.1)). A solver or QP solver whose plug-in the installed
  CasADi lacks is refused, and so is a setting of the scheme not chosen (:data:`SCHEME_SETTINGS`). ``deadline`` [s] or none: a slower sample counts as failed (real-time
  emulation, not deterministic).
- ``estimator`` (true | ekf) and the EKF's ``ekf_sigma_*`` (speed [rad/s],
  torque [N·m], current [A], mwd [rad/s], bit and td process torques [N·m], disturbance
  drift [N·m/√s]).
- ``fallback``: a controller name (default soft-speed, tuned on the model) or ``none``.
- ``backend``: ``python`` (default: numba kernels, CasADi's QP interface), ``casadi`` (the iteration as the one
  CasADi Function the C is generated from, evaluated by CasADi's virtual machine) or ``c`` — the sample
  exported as C (:mod:`controllers.nmpc_export`: the RTI with daqp, either estimator, no deadline),
  compiled with the system C compiler into a cache and run through ctypes.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import casadi
import control
import numpy as np

from controllers.estimators import ESTIMATORS
from controllers.industrial import INDUSTRIAL, build_industrial
from controllers.nmpc import NMPC_DEFAULTS, SCHEMES, SOLVERS, Nmpc
from controllers.prediction import PredictionModel
from controllers.nmpc_export import BACKENDS, exportable, require_tools
from controllers.rti import GLOBALIZATIONS, QP_SOLVERS, STARTS, missing_qp_plugin
from plants.catalog import PLANTS
from plants.friction import FrictionLaw
from plants.rom import RomPlant, balanced_channels, reduce_plant
from plants.sources import PlantSource
from plants.validation import ConfigError, require_integer, require_nonnegative, require_positive, whole_multiple

__all__ = ["build_nmpc", "NMPC_KEYS", "MAX_DEFAULT_MODEL_STATES", "MEASURED_SOLVE_TIME", "expected_solve_time",
           "SlowModelWarning", "PoorModelWarning", "ROM_STEADY_GAIN_TOLERANCE", "SCHEME_SETTINGS",
           "validated_settings"]

#: A run's plant with more states than this is predicted by default with its balanced ROM, not itself.
MAX_DEFAULT_MODEL_STATES = 40
#: Median IPOPT solve per sample [s] against the prediction model's states: phase2-stick-slip on the
#: 200-DOF, default settings (2 s horizon, 50 ms samples), the 2-DOF and ROMs of order 8-64, 3 s
#: simulated each, IPOPT to 1e-8; measured 2026-12-17 (``bench/bench_nmpc.py``, its table against the model
#: order).
MEASURED_SOLVE_TIME = ((4, 0.0095), (8, 0.0173), (16, 0.0433), (32, 0.150), (64, 0.728))
#: Beyond the largest measured model: the growth from 32 to 64 states (n^2.3) and a dense
#: factorisation's (n^3) bound the extrapolation.
_EXTRAPOLATION_EXPONENTS = (2.3, 3.0)


class SlowModelWarning(UserWarning):
    """A prediction model asked for explicitly whose converged solves will be far slower than its sample period."""


class PoorModelWarning(UserWarning):
    """The default prediction model, a plant's balanced ROM, misses the plant's steady response to torque."""


#: The default ROM warns when its steady speed per torque (top drive or bit, the drive closed) is further than
#: this (relative) from its plant's: the paper's 200-DOF's ROM 16 is within 3.4e-4 in both phases, Well B's
#: (its rigid-body mode ranked 73rd of its Hankel values) keeps 7e-5 of it (measured 2026-12-17).
ROM_STEADY_GAIN_TOLERANCE = 0.1


def _steady_gain_error(plant, rom) -> float:
    """The largest relative error of ``rom``'s steady speeds (top drive, bit) per torque command, the drive's current
    loop closed, against ``plant``'s — the response balanced truncation can lose on a string with little damping to
    ground."""
    full, reduced = (np.asarray(control.dcgain(balanced_channels(p, "torque")))[:2, 0] for p in (plant, rom))
    return float(np.max(np.abs(reduced - full) / np.abs(full)))


def expected_solve_time(n_states: int) -> tuple[float, float]:
    """(low, high) median solve time per sample [s] of a prediction model of ``n_states`` states on this
    kind of machine: interpolated (log-log) in :data:`controllers.nmpc_setup.MEASURED_SOLVE_TIME`, low = high
    there; beyond its largest model extrapolated as n^2.3 (low: the measured growth from 32 to 64 states)
    and n^3 (high: a dense factorisation's)."""
    if n_states <= MEASURED_SOLVE_TIME[0][0]:
        return (MEASURED_SOLVE_TIME[0][1],) * 2
    for (n0, t0), (n1, t1) in zip(MEASURED_SOLVE_TIME, MEASURED_SOLVE_TIME[1:]):
        if n_states <= n1:
            t = t0 * (t1 / t0) ** (math.log(n_states / n0) / math.log(n1 / n0))
            return t, t
    n_top, t_top = MEASURED_SOLVE_TIME[-1]
    low, high = (t_top * (n_states / n_top) ** e for e in _EXTRAPOLATION_EXPONENTS)
    return low, high

#: The ``controller.*`` keys of the NMPC (the keys of :data:`controllers.nmpc.NMPC_DEFAULTS`).
NMPC_KEYS = tuple(NMPC_DEFAULTS)
_POSITIVE = ("dt", "horizon", "drive_dt", "ipopt_mu_init", "weight_bit", "weight_rate", "friction_smoothing",
             "torque_limit", "torque_rate_limit", "voltage_limit", "current_time_constant", "ekf_sigma_speed",
             "ekf_sigma_torque", "ekf_sigma_current", "ekf_sigma_mwd")
#: The settings only one scheme reads (given for the other scheme they would do nothing, so they are refused).
SCHEME_SETTINGS = {"rti": ("qp_solver", "rti_tolerance", "rti_iterations", "rti_globalization", "rti_start"),
                   "converged": ("solver", "max_iter", "nlp_tolerance", "ipopt_mu_init")}
_NONNEGATIVE = ("rti_tolerance", "weight_td", "weight_floor", "speed_floor", "ekf_sigma_bit", "ekf_sigma_td", "ekf_sigma_disturbance")


def validated_settings(settings: dict) -> dict:
    """The NMPC's settings: ``settings`` over :data:`~controllers.nmpc.NMPC_DEFAULTS`, each checked (kind, range,
    consistency, the solvers' plug-ins, a compiler for the C backend) — all that does not depend on a plant."""
    for key in settings:
        if key not in NMPC_DEFAULTS:
            raise ConfigError(f"controller.{key}: not a setting of 'nmpc'; valid: {', '.join(NMPC_KEYS)}")
    s = {**NMPC_DEFAULTS, **settings}
    for key in _POSITIVE:
        s[key] = require_positive(f"controller.{key}", s[key])
    for key in _NONNEGATIVE:
        s[key] = require_nonnegative(f"controller.{key}", s[key])
    if s["speed_floor"] >= 1.0:
        raise ConfigError(f"controller.speed_floor = {s['speed_floor']!r}: expected a fraction of the reference in [0, 1)")
    if s["horizon"] < s["dt"] * (1 - 1e-9):
        raise ConfigError(f"controller.horizon = {s['horizon']!r} s: shorter than the sample period "
                          f"controller.dt = {s['dt']!r} s; expected horizon >= dt")
    n = round(s["horizon"] / s["dt"])
    if abs(n * s["dt"] - s["horizon"]) > 1e-9 * s["horizon"]:
        raise ConfigError(f"controller.horizon = {s['horizon']!r} s: expected a whole multiple of controller.dt = {s['dt']!r} s")
    if not whole_multiple(s["dt"], s["drive_dt"]):
        raise ConfigError(f"controller.drive_dt = {s['drive_dt']!r} s: expected a period that divides controller.dt "
                          f"= {s['dt']!r} s (a whole number of the drive's ticks to a sample, so <= dt)")
    s["torque_min"] = -s["torque_limit"] if s["torque_min"] is None else float(s["torque_min"])
    s["torque_max"] = s["torque_limit"] if s["torque_max"] is None else float(s["torque_max"])
    lo, hi = s["torque_min"], s["torque_max"]
    if not lo < hi:
        raise ConfigError(f"controller.torque_min = {lo!r} is not below controller.torque_max = {hi!r}: "
                          "the torque bounds are infeasible")
    if lo < -s["torque_limit"] or hi > s["torque_limit"]:
        raise ConfigError(f"controller.torque_min/torque_max = {lo!r}/{hi!r}: expected within "
                          f"±controller.torque_limit = {s['torque_limit']!r} N·m")
    if s["scheme"] not in SCHEMES:
        raise ConfigError(f"controller.scheme = {s['scheme']!r}: unknown; expected one of {', '.join(SCHEMES)}")
    _require_solver(s, "qp_solver", QP_SOLVERS, _missing_qp_plugins, s["scheme"] == "rti")
    if s["rti_globalization"] not in GLOBALIZATIONS:
        raise ConfigError(f"controller.rti_globalization = {s['rti_globalization']!r}: unknown; expected one of "
                          f"{', '.join(GLOBALIZATIONS)}")
    if s["rti_start"] not in STARTS:
        raise ConfigError(f"controller.rti_start = {s['rti_start']!r}: unknown; expected one of {', '.join(STARTS)}")
    _require_solver(s, "solver", SOLVERS, _missing_plugins, s["scheme"] == "converged")
    if s["backend"] not in BACKENDS:
        raise ConfigError(f"controller.backend = {s['backend']!r}: unknown; expected one of {', '.join(BACKENDS)}")
    if s["backend"] != "python" and (why := exportable(s, s["backend"] == "c")) is not None:
        raise ConfigError(f"controller.backend = {s['backend']}: {why}")
    if s["backend"] == "c":
        require_tools()
    if s["estimator"] is True:  # ``--set controller.estimator=true``: the command line reads the word as a boolean
        s["estimator"] = "true"
    if s["estimator"] not in ESTIMATORS:
        raise ConfigError(f"controller.estimator = {s['estimator']!r}: unknown; expected one of {', '.join(ESTIMATORS)}")
    require_integer("controller.rti_iterations", s["rti_iterations"], 1)
    require_integer("controller.max_iter", s["max_iter"], 0)
    if s["nlp_tolerance"] is not None:
        s["nlp_tolerance"] = require_positive("controller.nlp_tolerance", s["nlp_tolerance"])
    if s["deadline"] is not None and s["deadline"] != "none":
        s["deadline"] = require_positive("controller.deadline", s["deadline"])
    else:
        s["deadline"] = None
    for scheme, keys in SCHEME_SETTINGS.items():
        if scheme != s["scheme"] and (given := [k for k in keys if k in settings]):
            chosen = f"controller.scheme = {s['scheme']}" + ("" if "scheme" in settings else " (the default)")
            raise ConfigError(f"controller.{given[0]} = {settings[given[0]]!r}: a setting of scheme {scheme}, which "
                              f"{chosen} does not read; expected controller.scheme = {scheme}, or no "
                              + " and no ".join(f"controller.{k}" for k in given))
    return s


def _require_solver(s: dict, key: str, choices, missing, used: bool) -> None:
    """``controller.KEY`` names one of ``choices``, and, when the scheme ``used`` it, one whose CasADi plug-ins
    (``missing(name)``: those this CasADi lacks) are all installed."""
    if s[key] not in choices:
        raise ConfigError(f"controller.{key} = {s[key]!r}: unknown; expected one of {', '.join(choices)}")
    if used and (lacking := missing(s[key])):
        present = [name for name in choices if not missing(name)]
        raise ConfigError(f"controller.{key} = {s[key]!r}: the installed CasADi {casadi.__version__} lacks the "
                          f"{' and '.join(lacking)} plug-in; available here: {', '.join(present) or 'none'}")


def _missing_qp_plugins(qp_solver: str) -> list[str]:
    """The CasADi conic plug-in that ``qp_solver`` needs, if this CasADi lacks it."""
    plugin = missing_qp_plugin(qp_solver)
    return [plugin] if plugin else []


def _missing_plugins(solver: str) -> list[str]:
    """The CasADi plug-ins (NLP solver, and QP solver for sqp) that ``solver`` needs and this CasADi lacks."""
    plugin, options = SOLVERS[solver]
    missing = [] if casadi.has_nlpsol(plugin) else [plugin]
    qp = options.get("qpsol")
    return missing + ([qp] if qp and not casadi.has_conic(qp) else [])


def _order(s: dict) -> int:
    order = s["model_order"]
    if isinstance(order, bool) or not isinstance(order, int):
        raise ConfigError(f"controller.model_order = {order!r}: expected an integer")
    return order


def _model_plant(plant, scenario, s: dict):
    """The prediction model's plant that ``s["model"]`` names, and for a default that is not the plant
    itself the reason (for metrics.json), else None."""
    name = s["model"]
    if name is None or name == "plant":
        n = plant.linear_part().nstates
        if n <= MAX_DEFAULT_MODEL_STATES:
            return plant, None
        order = _order(s)
        if name is None:  # balanced with the drive closed: the system the NMPC predicts
            rom = reduce_plant(plant, order=order, channels="torque")
            error = _steady_gain_error(plant, rom)
            if error > ROM_STEADY_GAIN_TOLERANCE:
                warnings.warn(f"controller.model: {plant.name!r} has {n} states and is predicted by default with its "
                              f"balanced ROM of order {order}, whose steady speed per torque is {error:.0%} off the "
                              "plant's (balanced truncation ranked its slow modes low); name a model "
                              "(controller.model = a catalog plant or a plant file) or raise controller.model_order",
                              PoorModelWarning, stacklevel=3)
            return rom, (f"the run's plant has {n} states, more than {MAX_DEFAULT_MODEL_STATES}: predicted with its "
                         f"balanced ROM of order {order}")
        if s["scheme"] != "converged":  # the real-time iteration's cost hardly depends on the model's order
            return plant, None
        low, high = expected_solve_time(n)
        span = f"{low:.2g} s" if low == high else f"{low:.2g}-{high:.2g} s"
        warnings.warn(f"controller.model = plant: {plant.name!r} has {n} states; expect about {span} per solve "
                      f"against a {s['dt']:g} s sample period (its ROM of order {order}, the default for more "
                      f"than {MAX_DEFAULT_MODEL_STATES} states, about {expected_solve_time(order)[0] * 1e3:.0f} ms)",
                      SlowModelWarning, stacklevel=3)
        return plant, None
    if name == "rom":  # balanced with the drive closed: the system the NMPC predicts
        return PlantSource("rom", "rom").build(scenario.phase, {"rom.order": _order(s), "rom.of": s["model_of"],
                                                                "rom.channels": "torque"}), None
    if str(name).endswith(".toml"):
        if not Path(name).is_file():
            raise ConfigError(f"controller.model = {name!r}: no such plant file")
        return PlantSource("file", str(name)).build(scenario.phase, {}), None
    if name not in PLANTS:
        raise ConfigError(f"controller.model = {name!r}: expected 'plant', 'rom', a plant name "
                          f"({', '.join(PLANTS)}) or a plant file (.toml)")
    return PlantSource("catalog", name).build(scenario.phase, {}), None


def _model_friction(model_plant, s: dict):
    fr = model_plant.friction
    changes = {k: s[f"model_{k}"] for k in ("mu_static", "mu_coulomb", "stribeck_decay") if s[f"model_{k}"] is not None}
    if not changes:
        return fr
    try:
        return FrictionLaw(**{"mu_static": fr.mu_static, "mu_coulomb": fr.mu_coulomb,
                              "stribeck_decay": fr.stribeck_decay, "velocity_threshold": fr.velocity_threshold,
                              **changes})
    except ConfigError as error:
        raise ConfigError(f"controller.model_{str(error).removeprefix('friction.')}") from None


def build_nmpc(plant, scenario, settings: dict | None = None, model_plant=None) -> Nmpc:
    """The NMPC for running ``plant`` under ``scenario``, predicting with ``model_plant`` if given,
    else with the model ``settings["model"]`` names."""
    s = validated_settings(dict(settings or {}))
    if model_plant is not None and s["model"] is not None:
        raise ConfigError("controller.model: the prediction model is given twice (the study's design plant and model)")
    model_plant, default_note = (model_plant, None) if model_plant is not None else _model_plant(plant, scenario, s)
    wob = scenario.wob if s["model_wob"] is None else require_nonnegative("controller.model_wob", s["model_wob"])
    model = PredictionModel.from_plant(model_plant, wob, s["dt"], s["friction_smoothing"],
                                       s["current_time_constant"], _model_friction(model_plant, s))
    fallback = None
    if s["fallback"] != "none":
        if s["fallback"] not in INDUSTRIAL:
            raise ConfigError(f"controller.fallback = {s['fallback']!r}: expected a feedback controller "
                              f"({', '.join(INDUSTRIAL)}) or none")
        fallback = build_industrial(s["fallback"], model_plant,
                                    {"dt": s["dt"], "torque_limit": s["torque_limit"]})
    description = {"model_used": model.name, "model_states": model.nx, "model_wob_used": wob}
    if isinstance(model_plant, RomPlant):
        description["model_rom"] = {"of": model_plant.full.name, "order": model_plant.order,
                                    "channels": model_plant.channels}
    if default_note:
        description["model_default"] = default_note
    return Nmpc(model, s, fallback, description)
