"""Named plant configurations (MODEL.md §3.1, §3.2).

Each family maps a flat dictionary of dotted parameters (the keys ``--set``
accepts, SI units) to a plant. Defaults depend on the drilling phase (1: 500 m,
2: 2000 m), which a scenario names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from plants.chain import Chain, uniform_pipe_chain
from plants.friction import FrictionLaw
from plants.plant import Bit, LumpedPlant
from plants.sections import PipeSection
from plants.topdrive import TopDrive
from plants.validation import ConfigError, require_nonnegative, require_positive
from plants.well_b import (build_well_b, build_well_b_lumped, build_well_b_two_dof, well_b_defaults,
                           well_b_lumped_defaults)

__all__ = ["PlantFamily", "PLANTS", "plant_defaults", "build_plant", "PHASES"]

#: The paper's two wells: phase 1 (500 m string) and phase 2 (2000 m).
PHASES = (1, 2)

# Table 1: the paper's dc-motor top drive and the friction law, shared by all its models.
_TOP_DRIVE = {
    "top_drive.kind": "dc-motor",
    "top_drive.inductance": 0.005,
    "top_drive.resistance": 0.01,
    "top_drive.motor_constant": 6.0,
    "top_drive.gear_ratio": 7.2,
    "top_drive.damping": 425.0,
}
_FRICTION = {
    "friction.mu_static": 0.8,
    "friction.mu_coulomb": 0.5,
    "friction.stribeck_decay": 0.9,
    "friction.velocity_threshold": 1e-6,
}
# Bit radius is half the printed diameter (MODEL.md §3.1: 26-inch and 16-inch bits).
_BIT_RADIUS = {1: 0.3302, 2: 0.2032}
_BIT_DAMPING = {1: 30.0, 2: 40.0}


def _two_dof_defaults(phase: int) -> dict:
    table2 = {  # string.length is Table 2's l: it sets the pipe impedance, not the dynamics
        1: {"string.length": 500.0, "string.stiffness": 1892.0, "string.damping": 10.0, "bit.inertia": 482.3},
        2: {"string.length": 2000.0, "string.stiffness": 473.0, "string.damping": 42.0, "bit.inertia": 529.0},
    }[phase]
    return {
        **_TOP_DRIVE,
        "top_drive.inertia": 2122.3,
        **table2,
        "bit.damping": _BIT_DAMPING[phase],
        "bit.radius": _BIT_RADIUS[phase],
        **_FRICTION,
    }


def _multi_dof_defaults(phase: int) -> dict:
    return {
        "n_dof": 200,
        **_TOP_DRIVE,
        "top_drive.inertia": 25.0,
        "string.length": {1: 500.0, 2: 2000.0}[phase],
        "string.polar_moment": 1.884e-5,
        "string.shear_modulus": 79.6e9,
        "string.density": 7850.0,
        "string.kv_damping": 0.001,
        "string.ground_damping": 0.0,
        "bit.inertia": 312.0,
        "bit.damping": _BIT_DAMPING[phase],
        "bit.radius": _BIT_RADIUS[phase],
        **_FRICTION,
    }


def _parts(params: dict) -> tuple[TopDrive, Bit, FrictionLaw]:
    def group(prefix: str) -> dict:
        return {k.split(".", 1)[1]: v for k, v in params.items() if k.startswith(prefix + ".")}

    return TopDrive(**group("top_drive")), Bit(**group("bit")), FrictionLaw(**group("friction"))


def _build_two_dof(name: str, params: dict) -> LumpedPlant:
    top_drive, bit, friction = _parts(params)
    if "string.length" in params:
        require_positive("string.length", params["string.length"])
    stiffness = require_positive("string.stiffness", params["string.stiffness"])
    damping = require_nonnegative("string.damping", params["string.damping"])
    chain = Chain(inertias=(), stiffness=(stiffness,), damping=(damping,))
    return LumpedPlant(name, top_drive, chain, bit, friction, tuple(params.items()))


def _build_multi_dof(name: str, params: dict) -> LumpedPlant:
    top_drive, bit, friction = _parts(params)
    chain = uniform_pipe_chain(
        params["n_dof"],
        length=params["string.length"],
        polar_moment=params["string.polar_moment"],
        shear_modulus=params["string.shear_modulus"],
        density=params["string.density"],
        kv_damping=params["string.kv_damping"],
        ground_damping=params["string.ground_damping"],
    )
    section = PipeSection(
        params["string.length"], params["string.polar_moment"], params["string.shear_modulus"],
        params["string.density"], params["n_dof"] - 2, params["string.kv_damping"], params["string.ground_damping"],
        label="string",
    )
    return LumpedPlant(name, top_drive, chain, bit, friction, tuple(params.items()), (section,))


# Shared by the published torque-driven models (REFERENCES.md §1): table damping, bit and friction.
_PUBLISHED = {
    "top_drive.kind": "torque",
    "top_drive.damping": 425.0,
    "bit.inertia": 471.9698,
    "bit.damping": 50.0,
    "bit.radius": 0.155575,
    **_FRICTION,
}


def _navarro_lopez_defaults(phase) -> dict:
    # Navarro-López & Cortés 2007, values as encoded in public code (REFERENCES.md §1).
    return {**_PUBLISHED, "top_drive.inertia": 2122.0, "string.stiffness": 861.5336, "string.damping": 172.3067}


#: Cheng, Wu & Chen 2018 4-DOF (REFERENCES.md §1): rotary table, drill pipes, collars, bit.
_CHENG_CHAIN = Chain(inertias=(2782.25, 750.0), stiffness=(698.063, 1080.0, 907.48), damping=(139.6126, 190.0, 181.49))


def _cheng_defaults(phase) -> dict:
    return {**_PUBLISHED, "top_drive.inertia": 930.0}


def _build_cheng(name: str, params: dict) -> LumpedPlant:
    top_drive, bit, friction = _parts(params)
    return LumpedPlant(name, top_drive, _CHENG_CHAIN, bit, friction, tuple(params.items()))


@dataclass(frozen=True)
class PlantFamily:
    """A named plant configuration: its description, phase defaults and builder (a lumped or a distributed plant)."""

    description: str
    defaults: Callable[[int], dict]
    build: Callable[[str, dict], object]


#: The named plants (``workbench list``): name → family with its description, defaults and builder.
PLANTS: dict[str, PlantFamily] = {
    "two-dof": PlantFamily(
        "the paper's 2-DOF model (Table 2): top drive + BHA, one spring", _two_dof_defaults, _build_two_dof
    ),
    "multi-dof": PlantFamily(
        "the paper's N-DOF model (Table 3, N = n_dof, default 200) built from the pipe",
        _multi_dof_defaults,
        _build_multi_dof,
    ),
    "navarro-lopez-2dof": PlantFamily(
        "Navarro-López & Cortés 2007: rotary table + BHA, torque-driven", _navarro_lopez_defaults, _build_two_dof,
    ),
    "cheng-4dof": PlantFamily(
        "Cheng, Wu & Chen 2018: table, pipes, collars, bit; torque-driven", _cheng_defaults, _build_cheng,
    ),
    "aarsnes-shor-well-b": PlantFamily(
        "Aarsnes & Shor 2018, Well B: distributed string (pipe + BHA) in a 60° well, friction along it; torque-driven",
        well_b_defaults, build_well_b,
    ),
    "well-b-200dof": PlantFamily(
        "Well B as the N-DOF lumped chain of its sections (N = n_dof, default 200); no friction along the string",
        well_b_lumped_defaults, build_well_b_lumped,
    ),
    "well-b-2dof": PlantFamily(
        "Well B as a designer's 2-DOF model (series stiffness, pipe inertia halved, BHA at the bit); "
        "no friction along the string", well_b_defaults, build_well_b_two_dof,
    ),
}

#: Families whose parameters depend on the drilling phase.
PHASED = ("two-dof", "multi-dof")


def _family(name: str) -> PlantFamily:
    try:
        return PLANTS[name]
    except KeyError:
        raise ConfigError(f"plant = {name!r}: unknown; expected one of {', '.join(PLANTS)}") from None


def plant_defaults(name: str, phase: int | None) -> dict:
    """The default parameters of plant ``name`` for drilling ``phase`` (1 or 2; ignored by published models), SI."""
    family = _family(name)
    if name in PHASED and phase not in PHASES:
        raise ConfigError(
            f"plant {name!r} needs the drilling phase (1 or 2) from the scenario; got phase = {phase!r} "
            "(give a scenario of that phase, e.g. --scenario phase2-smooth)"
        )
    return family.defaults(phase)


def build_plant(name: str, phase: int | None, overrides: dict | None = None) -> LumpedPlant:
    """Build plant ``name`` for ``phase`` with dotted-key ``overrides`` (SI units).

    Unknown keys raise :class:`~plants.validation.ConfigError` listing the valid ones.
    """
    params = plant_defaults(name, phase)
    for key, value in (overrides or {}).items():
        if key not in params:
            raise ConfigError(f"--set {key}: not a parameter of plant {name!r}; valid: {', '.join(params)}")
        params[key] = value
    return _family(name).build(name, params)
