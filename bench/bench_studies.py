"""Study benchmarks: wall time of the shipped studies with --jobs 1 and --jobs 2, per-case cost by plant.

``python bench/bench_studies.py [STUDY.toml ...]`` runs the named ones only (a file name in ``studies/`` or a
path to a study file, relative to the working folder; each is loaded before any runs, and one that cannot be is refused in one line, exit 2).
Each study runs into a fresh temporary directory (nothing skipped), through
the same code as ``workbench study run``; the --jobs 2 run's is kept and named, the --jobs 1 run's
removed once its per-case costs are read. Prints a Markdown table; the
parallel speed-up is the --jobs 1 wall time over the --jobs 2 one.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

from plants.validation import ConfigError
from workbench import study

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ("fidelity.toml", "stick_slip_map.toml")


def _timed(spec, jobs: int) -> tuple[float, Path, dict]:
    out = Path(tempfile.mkdtemp(prefix="bench_study_"))
    start = time.perf_counter()
    counts = study.run(spec, out, jobs=jobs, progress=False, command=f"bench: jobs={jobs}")
    return time.perf_counter() - start, out, counts


def _per_plant(out: Path) -> dict:
    costs: dict = {}
    for path in (out / "cases").glob("*/metrics.json"):
        record = json.loads(path.read_text())
        costs.setdefault(record["plant"], []).append(record["wall_time"])
    return {plant: (sum(v) / len(v), len(v)) for plant, v in sorted(costs.items())}


def _study_path(name: str) -> Path:
    """A study file given as a path (any name with a folder in it), or by its name in ``studies/``."""
    path = Path(name)
    return path if path.is_file() or path.parent != Path(".") else ROOT / "studies" / name


def main(specs: dict) -> None:
    """Time each study of ``specs`` ({name: loaded study}) and print the tables."""
    print("| study | cases | --jobs 1 [s] | --jobs 2 [s] | speed-up | failed |")
    print("|---|---:|---:|---:|---:|---:|")
    per_plant, kept = {}, []
    for name, spec in specs.items():
        t1, out1, counts = _timed(spec, 1)
        t2, out2, _ = _timed(spec, 2)
        kept.append(f"{name}: {out2}")
        per_plant[name] = _per_plant(out1)
        shutil.rmtree(out1)  # its costs are read; the --jobs 2 run's report is the one kept
        print(f"| {name} | {counts['planned']} | {t1:.0f} | {t2:.0f} | {t1 / t2:.2f} | {counts['failed']} |", flush=True)
    print("\nPer-case cost by plant (--jobs 1, wall time of simulate + controller set-up):\n")
    print("| study | plant | cases | mean per case [s] |")
    print("|---|---|---:|---:|")
    for name, plants in per_plant.items():
        for plant, (mean, n) in plants.items():
            print(f"| {name} | {plant} | {n} | {mean:.2f} |")
    print("\nReports of the --jobs 2 runs: " + "; ".join(kept))
    print("\nTargets: fidelity.toml <= 600 s and the 12 x 12 map on the 200-DOF <= 300 s with --jobs 2; speed-up >= 1.7.")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("studies", nargs="*", metavar="STUDY.toml",
                        help=f"a study file, or its name in studies/ (default: {', '.join(STUDIES)})")
    specs = {}
    for name in parser.parse_args().studies or STUDIES:
        try:
            specs[name] = study.load(_study_path(name))
        except ConfigError as error:
            parser.error(str(error))  # one line, exit 2, before anything runs
    main(specs)
