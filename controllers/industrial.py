"""The top-drive controllers the industry uses (REFERENCES.md §3), with tuning rules from the plant.

Every one is a PI on a speed error, e = ω_ref − ω_td − c, plus a torque term f:
T* = K_p·e + K_i·∫e dt + f, where a small linear filter on the measurements
gives the speed correction c [rad/s] and f [N·m]:

- ``pi``: stiff speed control, c = f = 0; K_p = 50·Z, K_i = 5·J_td (the open simulator's "stiff"),
  K_p capped at J_td·π/(4·dt) where 50·Z would put the loop's crossover beyond a quarter of Nyquist.
- ``soft-speed``: the tuned PI, K_p = k·Z (k = 4), K_i = (2π·f_t)²·J_td with f_t the first
  torsional frequency with the top end held; optional inertia compensation f = J_comp·dω_td/dt.
- ``soft-torque``: c = HPF(torque_surface)/Z_st (Z_st = 4·Z), the surface torque from a torque sub,
  high-pass filtered (corner f_1/10) so the mean drilling torque passes; stiff inner PI (capped as ``pi``).
- ``z-torque``: c = α·HPF(τ̂_pipe)/Z with τ̂_pipe = τ_motor − J_td·dω_td/dt, low-pass filtered
  (0.1 s) and high-pass filtered (20 s), α = 0.25 as in the open implementation; stiff inner PI.

soft-torque and z-torque limit their speed correction to ±50 % of ω_ref
(``correction_limit``), as field systems bound the speed modulation.

Units: gains K_p [N·m·s/rad], K_i [N·m/rad], Z [N·m·s/rad], frequencies [Hz], time constants [s].
"""

from __future__ import annotations

import math

import numpy as np

from controllers.linear import LinearController
from plants.drive import DriveLimits
from plants.modes import natural_frequencies
from plants.validation import ConfigError, require_finite, require_nonnegative, require_positive

__all__ = ["CONTROLLER_KEYS", "INDUSTRIAL", "SAMPLE_PERIOD", "build_industrial", "check_industrial", "build_pi", "build_soft_speed",
           "build_soft_torque", "build_z_torque"]

_ERROR = np.array([1.0, -1.0, 0.0, 0.0])  # ω_ref − ω_td as a row on (ω_ref, ω_td, torque_surface, torque_td)


def _impedance(plant, given):
    if given is not None:
        return require_positive("controller.impedance", given)
    z = plant.impedance
    if z is None:
        raise ConfigError(
            f"plant {plant.name!r} has no pipe to take the impedance Z from: set controller.impedance [N·m·s/rad]"
        )
    return z


#: The industrial controllers' sample period [s] unless ``controller.dt`` is given (their drive ticks with them).
SAMPLE_PERIOD = 0.01


def _stiff_kp(plant, dt, z) -> tuple[float, str]:
    """K_p = 50·Z, capped at J_td·π/(4·dt) so that the speed loop's crossover K_p/J_td stays
    below a quarter of the Nyquist frequency (the paper's 25 kg·m² top drive with 50·Z would
    put it at 940 rad/s, beyond what a 10 ms loop and a current loop can follow)."""
    stiff, cap = 50.0 * z, plant.top_drive.inertia * math.pi / (4.0 * dt)
    return (stiff, "50·Z") if stiff <= cap else (cap, "J_td·π/(4·dt) (50·Z exceeds the sampled loop's reach)")


def _first_frequency(plant) -> float:
    """The string's first torsional frequency with the top end held [Hz] (how a drilling string
    rings under a speed-controlled top drive; a reduced model: its first oscillatory pole)."""
    return float(natural_frequencies(plant, 1, fixed_top=True)[0])


def _assemble(name, dt, kp, ki, torque_limit, gains, Ac=None, Bc=None, Cc=None, Dc=None, Cf=None, Df=None,
              correction_limit=None):
    """The PI on e = ω_ref − ω_td − c plus the torque term f, c and f from filter states s."""
    n = 0 if Ac is None else Ac.shape[0]
    Ac = np.zeros((0, 0)) if Ac is None else Ac
    Bc = np.zeros((0, 4)) if Bc is None else Bc
    Cc = np.zeros(n) if Cc is None else Cc
    Dc = np.zeros(4) if Dc is None else Dc
    Cf = np.zeros(n) if Cf is None else Cf
    Df = np.zeros(4) if Df is None else Df
    A = np.zeros((n + 1, n + 1))
    B = np.zeros((n + 1, 4))
    A[0, 0] = 1.0
    A[0, 1:] = -dt * Cc
    B[0] = dt * (_ERROR - Dc)
    A[1:, 1:] = Ac
    B[1:] = Bc
    C = np.concatenate([[ki], -kp * Cc + Cf])
    D = kp * (_ERROR - Dc) + Df
    if correction_limit is None:
        return LinearController(name, dt, A, B, C, D, torque_limit, gains)
    return LinearController(name, dt, A, B, C, D, torque_limit, {**gains, "correction_limit": correction_limit},
                            np.concatenate([[0.0], Cc]), Dc, correction_limit)


def _either(a: str, value_a, b: str, value_b, sets: str) -> None:
    """Refuse settings ``a`` and ``b`` given together where both set one gain (``sets`` says which): one would
    be dropped without a word."""
    if value_a is not None and value_b is not None:
        raise ConfigError(f"controller.{a} = {value_a!r} and controller.{b} = {value_b!r}: both set {sets}; "
                          "expected one of them")


def _check(dt, torque_limit, **gains):
    require_positive("controller.dt", dt)
    require_positive("controller.torque_limit", torque_limit)
    for key, value in gains.items():
        require_nonnegative(f"controller.{key}", value)


def build_pi(plant, dt=SAMPLE_PERIOD, kp=None, ki=None, torque_limit=DriveLimits.torque_limit, impedance=None) -> LinearController:
    """Stiff PI speed control: K_p = 50·Z (capped at J_td·π/(4·dt), so that the speed loop's crossover stays below a quarter of the Nyquist frequency of the sample period dt [s]), K_i = 5·J_td unless given."""
    require_positive("controller.dt", dt)
    _either("impedance", impedance, "kp", kp, "K_p (K_p = 50·Z)")
    kp, rule = _stiff_kp(plant, dt, _impedance(plant, impedance)) if kp is None else (kp, "given")
    ki = 5.0 * plant.top_drive.inertia if ki is None else ki
    _check(dt, torque_limit, kp=kp, ki=ki)
    return _assemble("pi", dt, kp, ki, torque_limit, {"kp": kp, "ki": ki, "kp_rule": rule})


def build_soft_speed(plant, dt=SAMPLE_PERIOD, k=None, f_t=None, kp=None, ki=None, j_comp=0.0, torque_limit=DriveLimits.torque_limit,
                     impedance=None) -> LinearController:
    """Tuned PI: K_p = k·Z [N·m·s/rad] (k = 4 unless given), K_i = (2π·f_t)²·J_td [N·m/rad], f_t [Hz] the first
    torsional frequency (top held) unless given; or K_p = ``kp``, K_i = ``ki`` given (the config's k and f_t are
    then their equivalents: kp/Z, or None without a Z, and √(ki/J_td)/2π); inertia compensation J_comp [kg·m²];
    sample period ``dt`` [s], ``torque_limit`` [N·m]."""
    _either("k", k, "kp", kp, "K_p (K_p = k·Z)")
    _either("impedance", impedance, "kp", kp, "K_p (K_p = k·Z)")
    _either("f_t", f_t, "ki", ki, "K_i (K_i = (2π·f_t)²·J_td)")
    j_td = plant.top_drive.inertia
    if kp is None:
        k = 4.0 if k is None else k
        _check(dt, torque_limit, k=k)
        kp = k * _impedance(plant, impedance)
    if ki is None:
        f_t = _first_frequency(plant) if f_t is None else require_positive("controller.f_t", f_t)
        ki = (2 * math.pi * f_t) ** 2 * j_td
    _check(dt, torque_limit, kp=kp, ki=ki, j_comp=j_comp)
    if k is None:  # (kp given: its rule's equivalents)
        k = None if plant.impedance is None else kp / plant.impedance
    if f_t is None:
        f_t = math.sqrt(ki / j_td) / (2 * math.pi)
    # f = J_comp·(ω_td − ω_prev)/dt, state ω_prev.
    Ac, Bc = np.zeros((1, 1)), np.array([[0.0, 1.0, 0.0, 0.0]])
    Cf, Df = np.array([-j_comp / dt]), np.array([0.0, j_comp / dt, 0.0, 0.0])
    return _assemble("soft-speed", dt, kp, ki, torque_limit,
                     {"kp": kp, "ki": ki, "k": k, "f_t": f_t, "j_comp": j_comp}, Ac, Bc, None, None, Cf, Df)


def _high_pass(dt, tau):
    """y = a·(y_prev + x − x_prev), a = τ/(τ + dt)."""
    return tau / (tau + dt)


def build_soft_torque(plant, dt=SAMPLE_PERIOD, z_st=None, tau_hp=None, kp=None, ki=None, torque_limit=DriveLimits.torque_limit,
                      impedance=None, correction_limit=0.5) -> LinearController:
    """Surface-torque feedback: c = HPF(torque_surface)/Z_st [rad/s], Z_st = 4·Z [N·m·s/rad], corner f_1/10 [Hz]
    (``tau_hp`` [s]); stiff inner PI; ``correction_limit`` the bound on c as a fraction of ω_ref.

    The matched value Z_st = Z over-corrects with a heavy top drive (the speed modulation hits its
    limit and the loop falls into a limit cycle): over the paper's plants and scenarios, 2·Z fails
    one case of twelve and 4·Z none (README, "Controllers").
    """
    require_positive("controller.dt", dt)
    if z_st is not None and kp is not None and impedance is not None:
        raise ConfigError(f"controller.impedance = {impedance!r}: not used, as controller.z_st and controller.kp are "
                          "given (Z sets only their rules, Z_st = 4·Z and K_p = 50·Z); expected at most two of them")
    z = _impedance(plant, impedance) if z_st is None or kp is None else None
    z_st = 4.0 * z if z_st is None else require_positive("controller.z_st", z_st)
    tau_hp = 10.0 / (2 * math.pi * _first_frequency(plant)) if tau_hp is None else require_positive("controller.tau_hp", tau_hp)
    kp, rule = _stiff_kp(plant, dt, z) if kp is None else (kp, "given")
    ki = 5.0 * plant.top_drive.inertia if ki is None else ki
    _check(dt, torque_limit, kp=kp, ki=ki, correction_limit=correction_limit)
    a, g = _high_pass(dt, tau_hp), 1.0 / z_st
    # states (y_prev, Ts_prev): y = a·y_prev − a·Ts_prev + a·Ts; c = g·y.
    Ac = np.array([[a, -a], [0.0, 0.0]])
    Bc = np.array([[0.0, 0.0, a, 0.0], [0.0, 0.0, 1.0, 0.0]])
    Cc, Dc = g * np.array([a, -a]), g * np.array([0.0, 0.0, a, 0.0])
    return _assemble("soft-torque", dt, kp, ki, torque_limit,
                     {"kp": kp, "ki": ki, "kp_rule": rule, "z_st": z_st, "tau_hp": tau_hp}, Ac, Bc, Cc, Dc,
                     correction_limit=correction_limit)


def build_z_torque(plant, dt=SAMPLE_PERIOD, alpha=0.25, tau_hp=20.0, tau_lp=0.1, kp=None, ki=None, torque_limit=DriveLimits.torque_limit,
                   impedance=None, correction_limit=0.5) -> LinearController:
    """Impedance matching: c = α·HPF(LPF(τ_motor − J_td·dω_td/dt))/Z [rad/s] (α dimensionless, ``tau_hp``,
    ``tau_lp`` [s], Z [N·m·s/rad]); stiff inner PI; ``correction_limit`` as a fraction of ω_ref.

    The pipe-torque estimate differentiates the measured speed, so it is low-pass
    filtered (τ_lp) before the high-pass (τ_hp) that removes the mean torque.
    """
    require_positive("controller.dt", dt)
    z = _impedance(plant, impedance)
    require_positive("controller.tau_hp", tau_hp)
    require_positive("controller.tau_lp", tau_lp)
    kp, rule = _stiff_kp(plant, dt, z) if kp is None else (kp, "given")
    ki = 5.0 * plant.top_drive.inertia if ki is None else ki
    _check(dt, torque_limit, kp=kp, ki=ki, alpha=alpha, correction_limit=correction_limit)
    j, g = plant.top_drive.inertia, alpha / z
    b, beta = math.exp(-dt / tau_lp), dt / tau_hp
    # states s = (ω_prev, τ̂_f, m): τ̂_raw = τ_motor − J·(ω − ω_prev)/dt; τ̂_f⁺ = b·τ̂_f + (1 − b)·τ̂_raw;
    # m⁺ = m + β·(τ̂_f − m) (the slow mean); c = g·(τ̂_f − m).
    Ac = np.array([[0.0, 0.0, 0.0], [(1 - b) * j / dt, b, 0.0], [0.0, beta, 1.0 - beta]])
    Bc = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, -(1 - b) * j / dt, 0.0, 1 - b], [0.0, 0.0, 0.0, 0.0]])
    Cc = g * np.array([0.0, 1.0, -1.0])
    return _assemble("z-torque", dt, kp, ki, torque_limit,
                     {"kp": kp, "ki": ki, "kp_rule": rule, "alpha": alpha, "tau_hp": tau_hp, "tau_lp": tau_lp,
                      "impedance": z},
                     Ac, Bc, Cc, np.zeros(4), correction_limit=correction_limit)


#: Settable keys of each controller (``--set controller.KEY=VALUE``).
CONTROLLER_KEYS = {
    "pi": ("dt", "kp", "ki", "torque_limit", "impedance"),
    "soft-speed": ("dt", "k", "f_t", "kp", "ki", "j_comp", "torque_limit", "impedance"),
    "soft-torque": ("dt", "z_st", "tau_hp", "kp", "ki", "torque_limit", "impedance", "correction_limit"),
    "z-torque": ("dt", "alpha", "tau_hp", "tau_lp", "kp", "ki", "torque_limit", "impedance", "correction_limit"),
}


#: The industrial controllers by name.
INDUSTRIAL = {"pi": build_pi, "soft-speed": build_soft_speed, "soft-torque": build_soft_torque,
              "z-torque": build_z_torque}


def check_industrial(name: str, settings: dict) -> None:
    """Refuse a key of ``settings`` that is not one of :data:`CONTROLLER_KEYS` ``[name]``, or a value that is not a
    number (every setting of these controllers is one; their ranges are checked when they are built)."""
    for key, value in settings.items():
        if key not in CONTROLLER_KEYS[name]:
            raise ConfigError(f"controller.{key}: not a setting of {name!r}; valid: {', '.join(CONTROLLER_KEYS[name])}")
        require_finite(f"controller.{key}", value)


def build_industrial(name: str, plant, settings: dict) -> LinearController:
    """The industrial controller ``name`` tuned for ``plant`` by its rules, ``settings`` (its keys of
    :data:`CONTROLLER_KEYS`) overriding."""
    check_industrial(name, settings)
    return INDUSTRIAL[name](plant, **settings)
