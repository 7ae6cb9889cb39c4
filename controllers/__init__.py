"""Top-drive controllers: discrete-time, physical gains, tuning rules from the plant."""

from controllers.base import Controller, TorqueController
from controllers.industrial import INDUSTRIAL, SAMPLE_PERIOD, build_industrial, check_industrial
from controllers.linear import CONTROLLER_INPUTS, LinearController
from controllers.open_loop import OpenLoop
from plants.validation import ConfigError, require_positive

__all__ = ["Controller", "TorqueController", "OpenLoop", "LinearController", "CONTROLLERS", "CONTROLLER_INPUTS", "build_controller",
           "controller_keys", "check_settings", "sample_periods"]

#: Controller names known to the command line, with a one-line description.
CONTROLLERS = {
    "open-loop": "the paper's drive: constant armature voltage V = K_m·n·ω_D (dc-motor), "
    "ω_D (speed source) or the scenario torque (torque source)",
    "pi": "stiff PI speed control (K_p = 50·Z, K_i = 5·J_td), anti-windup at the torque limit",
    "soft-speed": "tuned PI (K_p = 4·Z, K_i = (2π·f_t)²·J_td, f_t the first torsional frequency)",
    "soft-torque": "surface-torque feedback, high-pass filtered, into a stiff speed loop",
    "z-torque": "impedance matching: speed error corrected by the estimated pipe torque over Z",
    "nmpc": "nonlinear MPC on CasADi (multiple shooting, smooth friction), true state or EKF, fallback soft-speed",
}

def controller_keys(name: str) -> tuple[str, ...]:
    """The settable keys of controller ``name`` (none for the open loop)."""
    if name == "nmpc":
        from controllers.nmpc_setup import NMPC_KEYS  # CasADi is loaded only when asked for

        return NMPC_KEYS
    from controllers.industrial import CONTROLLER_KEYS

    return CONTROLLER_KEYS.get(name, ())


def check_settings(name: str, settings: dict) -> None:
    """Refuse the ``settings`` of controller ``name`` that no plant makes valid — an unknown key, a number given
    as text, an NMPC setting out of its range — before any plant is built (a study checks them at load, not in
    every case). What depends on the plant is checked when the controller is built (:func:`build_controller`)."""
    if name == "nmpc":
        from controllers.nmpc_setup import validated_settings  # CasADi is loaded only when asked for

        validated_settings(settings)
    elif name in INDUSTRIAL:
        check_industrial(name, settings)
    elif settings:
        raise ConfigError(f"controller.{next(iter(settings))}: unknown; the {name} controller has no settings")


def sample_periods(name: str, settings: dict) -> dict[str, float]:
    """The periods [s] at which controller ``name`` with ``settings`` runs, which no plant changes: ``dt``, its
    sample period, and for the NMPC ``drive_dt``, its drive's current loop (the industrial controllers' drive
    ticks with them); each the one given or its default; none for the open loop. The simulation step must divide
    each (:func:`workbench.sim.loop.simulate`); that ``drive_dt`` divides ``dt`` is :func:`check_settings`'."""
    if name == "nmpc":
        from controllers.nmpc import NMPC_DEFAULTS  # CasADi is loaded only when asked for

        defaults = {"dt": NMPC_DEFAULTS["dt"], "drive_dt": NMPC_DEFAULTS["drive_dt"]}
    elif name in INDUSTRIAL:
        defaults = {"dt": SAMPLE_PERIOD}
    else:
        return {}
    return {key: require_positive(f"controller.{key}", settings.get(key, value)) for key, value in defaults.items()}


def build_controller(name: str, plant, scenario, settings: dict | None = None, design=None):
    """The controller ``name`` tuned for ``plant`` (its tuning rules), with ``settings`` overriding; with a
    ``design`` plant, tuned on that one (the NMPC: predicting with it) to run on ``plant``."""
    settings = dict(settings or {})
    if design is not None and name != "nmpc":
        plant = design
    if name == "open-loop":
        check_settings(name, settings)
        return OpenLoop.from_plant(plant, scenario)
    if name == "nmpc":
        from controllers.nmpc_setup import build_nmpc  # CasADi is loaded only when asked for

        return build_nmpc(plant, scenario, settings, model_plant=design)
    if name not in INDUSTRIAL:
        raise ConfigError(f"controller = {name!r}: unknown; expected one of {', '.join(CONTROLLERS)}")
    return build_industrial(name, plant, settings)
