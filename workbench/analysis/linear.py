"""Linear analysis of a plant as plain data: torsional modes, pipe properties, equilibria, Hankel values.

Units: frequencies in Hz, speeds in rad/s, torques in N·m.
"""

from __future__ import annotations

from plants.distributed import LINEAR_DISKS, DistributedPlant
from plants.equilibria import equilibria
from plants.modes import natural_frequencies
from plants.rom import hankel_singular_values
from plants.validation import ConfigError

__all__ = ["linear_report"]


def linear_report(plant, scenario=None, modes: int = 5) -> dict:
    """The ``workbench linear`` answer as plain data.

    Every part that can be computed is; a part that cannot (Hankel singular values of a plant
    with undamped or rigid-body modes, equilibria of a singular linear part) is None, with the
    reason in ``notes``.
    """
    sections = plant.sections
    notes = []
    if isinstance(plant, DistributedPlant):
        notes.append(f"distributed plant: the natural frequencies are the continuum's (plants.wave_modes); the Hankel "
                     f"values and steady sliding states are of its lumped linearisation ({LINEAR_DISKS} disks, the "
                     "friction along the string left out)")

    def attempt(key, compute):
        try:
            return compute()
        except ConfigError as exc:
            notes.append(f"{key}: {exc}")
            return None

    hsv = attempt("hankel_singular_values", lambda: [float(s) for s in hankel_singular_values(plant)])
    frequencies = [float(f) for f in natural_frequencies(plant, modes)]
    if len(frequencies) < modes:
        notes.append(f"natural_frequencies_hz: {len(frequencies)} of the {modes} asked, all the plant has")
    report = {
        "plant": plant.name,
        "natural_frequencies_hz": frequencies,
        "wave_speed": [s.wave_speed for s in sections] if sections else None,
        "impedance": [s.impedance for s in sections] if sections else None,
        "equilibria": None,
        "hankel_singular_values": hsv,
    }
    if len(sections) == 1:
        report["wave_speed"], report["impedance"] = report["wave_speed"][0], report["impedance"][0]
    if scenario is not None:
        report["scenario"] = scenario.name
        report["equilibria"] = attempt("equilibria", lambda: [e.as_dict() for e in equilibria(plant, scenario)])
    report["notes"] = notes
    return report
