"""Where plants come from: the catalog, plant files and reduced models of either.

A :class:`PlantSource` knows which ``--set`` keys it accepts and builds its
plant for a scenario's phase. ``rom`` reduces ``rom.of`` (a catalog name or a
plant file; default ``multi-dof``) to ``rom.order`` states or to the smallest
order meeting ``rom.tolerance``, balanced in ``rom.channels`` (``command`` or
``torque``: :mod:`plants.rom`); the other keys go to the plant being reduced.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

from plants import PLANTS, build_plant, plant_defaults
from plants.catalog import PHASED
from plants.files import flatten_table, load_plant_file, read_plant_table
from plants.rom import RomPlant, SteadyGainWarning, reduce_plant, steady_gain_note
from plants.validation import ConfigError

__all__ = ["PlantSource", "ROM_KEYS", "plant_sources"]

#: The ``--set`` keys of a ``rom`` plant: its order, tolerance (dimensionless, per unit), channels and full plant.
ROM_KEYS = ("rom.order", "rom.tolerance", "rom.channels", "rom.of")
DEFAULT_ROM_OF = "multi-dof"


@dataclass(frozen=True)
class PlantSource:
    """kind: 'catalog' (name), 'file' (path) or 'rom' (reduce another source)."""

    kind: str
    name: str

    @property
    def label(self) -> str:
        """The name a study and its report use: a file's stem, else the plant's name."""
        return Path(self.name).stem if self.kind == "file" else self.name

    def _file_table(self) -> dict:
        return read_plant_table(Path(self.name))

    def keys(self, phase, rom_of: str | None = None) -> set[str]:
        """The override keys this source accepts."""
        if self.kind == "catalog":
            return set(plant_defaults(self.name, phase))
        if self.kind == "file":
            table = self._file_table()
            return {k for k in flatten_table(table) if "." in k and not k.startswith("rom.")} | (
                set(ROM_KEYS[:3]) if "rom" in table else set())
        return set(ROM_KEYS) | _of_source(rom_of).keys(phase)

    def takes_phase(self, rom_of: str | None = None) -> bool:
        """Whether this plant's parameters follow the scenario's drilling phase (the paper's two wells: a 500 m
        or a 2000 m string); a published model and a plant file have their own string (a ROM: its plant's)."""
        if self.kind == "catalog":
            return self.name in PHASED
        if self.kind == "file":
            return False
        return _of_source(rom_of).takes_phase()

    def build(self, phase, overrides: dict):
        """The plant at the phase ``phase`` (1 or 2, the paper's wells; ignored by plants that have none), with the
        source's overrides applied."""
        if self.kind == "catalog":
            return build_plant(self.name, phase, overrides)
        if self.kind == "file":
            plant = load_plant_file(Path(self.name), {k: v for k, v in overrides.items() if not k.startswith("rom.")})
            rom = dict(self._file_table().get("rom", {}))
            if not rom and not any(k.startswith("rom.") for k in overrides):
                return plant
            for key in ("order", "tolerance"):
                if f"rom.{key}" in overrides:
                    rom = {"channels": rom.get("channels", "command"), key: overrides[f"rom.{key}"]}
            channels = overrides.get("rom.channels", rom.get("channels", "command"))
            return _announced(reduce_plant(plant, rom.get("order"), rom.get("tolerance"), channels))
        of = overrides.get("rom.of", DEFAULT_ROM_OF)
        inner = {k: v for k, v in overrides.items() if k not in ROM_KEYS}
        full = _of_source(of).build(phase, inner)
        order, tolerance = overrides.get("rom.order"), overrides.get("rom.tolerance")
        if order is None and tolerance is None:
            raise ConfigError("plant 'rom' needs --set rom.order=R or --set rom.tolerance=TOL")
        return _announced(reduce_plant(full, order, tolerance, overrides.get("rom.channels", "command")))


def _announced(rom: RomPlant) -> RomPlant:
    """``rom``, with a :class:`~plants.rom.SteadyGainWarning` if its steady gains miss its full plant's."""
    note = steady_gain_note(rom, "rom.channels = torque")
    if note is not None:
        warnings.warn(f"plant 'rom' (order {rom.order} of {rom.full.name!r}, {rom.channels} channels): {note}",
                      SteadyGainWarning, stacklevel=3)
    return rom


def _of_source(of: str | None) -> PlantSource:
    of = of or DEFAULT_ROM_OF
    if str(of).endswith(".toml"):
        return PlantSource("file", str(of))
    if of not in PLANTS:
        raise ConfigError(f"rom.of = {of!r}: expected a plant name ({', '.join(PLANTS)}) or a plant file (.toml)")
    return PlantSource("catalog", of)


def plant_sources(names: list[str], files: list[str]) -> list[PlantSource]:
    """Sources for ``--plant`` names (catalog or ``rom``) and ``--plant-file`` paths."""
    sources = []
    for name in names:
        if name == "rom":
            sources.append(PlantSource("rom", "rom"))
        elif name in PLANTS:
            sources.append(PlantSource("catalog", name))
        else:
            raise ConfigError(f"plant = {name!r}: unknown; expected one of {', '.join([*PLANTS, 'rom'])}")
    for path in files:
        if not Path(path).is_file():
            raise ConfigError(f"--plant-file {path}: no such file")
        sources.append(PlantSource("file", str(path)))
    if not sources:
        raise ConfigError("no plant given: expected --plant NAME or --plant-file FILE")
    return sources
