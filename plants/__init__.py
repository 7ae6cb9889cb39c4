"""Plant descriptions: the linear string + top drive and the bit friction law."""

from plants.catalog import PLANTS, build_plant, plant_defaults
from plants.chain import Chain, uniform_pipe_chain
from plants.friction import FrictionLaw
from plants.plant import FRICTION_INPUT, Bit, LumpedPlant
from plants.topdrive import TOP_DRIVE_KINDS, TopDrive
from plants.validation import ConfigError

__all__ = [
    "PLANTS",
    "build_plant",
    "plant_defaults",
    "Chain",
    "uniform_pipe_chain",
    "FrictionLaw",
    "FRICTION_INPUT",
    "Bit",
    "LumpedPlant",
    "TOP_DRIVE_KINDS",
    "TopDrive",
    "ConfigError",
]
