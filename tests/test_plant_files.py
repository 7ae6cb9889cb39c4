"""Strings from geometry and plant files against analytic results (REFERENCES.md §2)."""

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

import plants
from plants.files import load_plant_file, plant_from_table
from plants.modes import natural_frequencies
from plants.validation import ConfigError

ROOT = Path(__file__).resolve().parents[1]
G, RHO = 79.6e9, 7850.0
C = math.sqrt(G / RHO)
FRICTION = {"mu_static": 0.8, "mu_coulomb": 0.5, "stribeck_decay": 0.9}


def _shaft(elements: int, length: float = 1000.0, bit_inertia: float = 1e-9, kind: str = "speed") -> dict:
    """A uniform 5-inch pipe, undamped; the bit disk is (nearly) massless unless given."""
    return {
        "top_drive": {"kind": kind, "inertia": 100.0, "damping": 0.0},
        "string": {"sections": [{"length": length, "outer_diameter": 0.127, "inner_diameter": 0.1086,
                                 "shear_modulus": G, "density": RHO, "elements": elements}]},
        "bit": {"inertia": bit_inertia, "damping": 0.0, "radius": 0.1},
        "friction": FRICTION,
    }


def test_fixed_free_shaft_frequencies_converge():
    # f_n = (2n − 1)·c/(4l); the issue asks for 0.5 % at 200 elements (second order: measured 2.6e-6, 2.3e-5).
    length = 1000.0
    exact = np.array([(2 * n - 1) * C / (4 * length) for n in (1, 2)])
    errors = []
    for elements in (25, 50, 100, 200):
        f = natural_frequencies(plant_from_table(_shaft(elements, length), "shaft", "shaft"), 2)
        errors.append(np.abs(f - exact) / exact)
    assert np.all(errors[-1] < 0.005)
    assert np.all(np.diff(np.array(errors), axis=0) < 0)  # converging as elements grow


def test_shaft_with_end_inertia_matches_transcendental_roots():
    # (ωl/c)·tan(ωl/c) = ρ·I_p·l/J_B: first two roots.
    length, j_b = 1000.0, 500.0
    plant = plant_from_table(_shaft(200, length, j_b), "shaft", "shaft")
    ratio = RHO * plant.sections[0].polar_moment * length / j_b
    roots = [brentq(lambda x: x * math.tan(x) - ratio, a + 1e-9, a + math.pi / 2 - 1e-9) for a in (0.0, math.pi)]
    exact = np.array(roots) * C / length / (2 * math.pi)
    assert np.all(np.abs(natural_frequencies(plant, 2) - exact) / exact < 0.005)


def test_two_disk_chain_frequency():
    table = {
        "top_drive": {"kind": "torque", "inertia": 2000.0, "damping": 0.0},
        "chain": {"inertias": [], "stiffness": [900.0], "damping": [0.0]},
        "bit": {"inertia": 500.0, "damping": 0.0, "radius": 0.1},
        "friction": FRICTION,
    }
    f = natural_frequencies(plant_from_table(table, "chain", "chain"), 1)[0]
    assert f == pytest.approx(math.sqrt(900.0 * (1 / 2000 + 1 / 500)) / (2 * math.pi), rel=1e-12)


def test_multi_section_static_stiffness_is_the_series_sum():
    plant = load_plant_file(ROOT / "studies" / "plant_files" / "pipe-hwdp-collars.toml")
    series = 1.0 / sum(1.0 / s.stiffness for s in plant.sections)
    assert plant.chain.static_stiffness == pytest.approx(series, rel=1e-12)
    sys = plant.linear_part()  # and in the assembled linear part (speed source at rest holding a bit torque)
    fixed = plant_from_table(
        {**_table_of(plant), "top_drive": {"kind": "speed", "inertia": 1.0, "damping": 0.0}}, "x", "x"
    ).linear_part()
    x = np.linalg.solve(fixed.A, -fixed.B[:, 1] * 1000.0)
    assert 1000.0 / (fixed.C @ x)[fixed.output_labels.index("twist")] == pytest.approx(series, rel=1e-10)
    assert sys.nstates == 2 * plant.n_disks  # twists, speeds and the armature current


def _table_of(plant) -> dict:
    import tomllib

    return tomllib.loads((ROOT / "studies" / "plant_files" / f"{plant.name}.toml").read_text())


def test_paper_plant_file_equals_the_catalog():
    from_file = load_plant_file(ROOT / "studies" / "plant_files" / "paper-phase2-200dof.toml")
    catalog = plants.build_plant("multi-dof", 2)
    assert from_file.chain == catalog.chain
    assert np.array_equal(from_file.linear_part().A, catalog.linear_part().A)


BAD = [
    (lambda t: t["string"]["sections"][0].update(length=-5.0), "string.sections[0].length"),
    (lambda t: t["string"]["sections"][0].update(inner_diameter=0.2), "inner_diameter"),
    (lambda t: t["string"]["sections"][0].update(density=0.0), "string.sections[0].density"),
    (lambda t: t["string"]["sections"][0].update(elements=0), "elements"),
    (lambda t: t["string"]["sections"][0].update(colour="red"), "unknown key 'colour'"),
    (lambda t: t["bit"].pop("radius"), "missing required key 'radius'"),
    (lambda t: t["bit"].update(radius=0.0), "bit.radius"),
    (lambda t: t["top_drive"].update(kind="dc-motor"), "missing required key 'inductance'"),
    (lambda t: t.update(chain={"inertias": [1.0], "stiffness": [1.0], "damping": [0.0]}), "exactly one of"),
    (lambda t: t.update(wellbore=1), "unknown key 'wellbore'"),
]


@pytest.mark.parametrize("mutate, words", BAD, ids=[b[1] for b in BAD])
def test_bad_plant_tables(mutate, words):
    table = copy.deepcopy(_shaft(10))
    mutate(table)
    with pytest.raises(ConfigError, match="shaft.toml") as err:
        plant_from_table(table, "shaft.toml", "shaft")
    assert words in str(err.value)


def test_chain_lists_of_inconsistent_length():
    table = copy.deepcopy(_shaft(10))
    del table["string"]
    table["chain"] = {"inertias": [10.0, 20.0], "stiffness": [1e3, 1e3], "damping": [1.0, 1.0, 1.0]}
    with pytest.raises(ConfigError, match=r"chain.stiffness has 2 entries: expected 3"):
        plant_from_table(table, "c.toml", "c")
