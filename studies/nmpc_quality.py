"""The real-time iteration against the converged scheme on every NMPC case of ``studies/fidelity.toml``.

    python studies/nmpc_quality.py --out reports/nmpc_quality [--jobs 2]

Writes two copies of the fidelity study's plants and scenarios with its NMPC controllers only, one with
``controller.scheme = converged`` and one with ``rti`` (each controller's other settings at their
defaults), runs both into ``OUT/converged`` and ``OUT/rti`` (resumable, as any study) and writes
``OUT/nmpc_quality.md``: for every case the two schemes' ``ssi``, ``stick_fraction`` and
``tracking_rms``, their steady-state failures, and whether they agree within the bounds of issue 14 —
ssi within 0.02, stick fraction within 0.01, tracking RMS within 10 % (or both below
:data:`TRACKING_FLOOR`) — and have the same verdict (ssi >= 0.15).
"""

from __future__ import annotations

import argparse
import math
import tomllib
from pathlib import Path

from workbench import study

FIDELITY = Path(__file__).with_name("fidelity.toml")
SCHEMES = ("converged", "rti")
#: Tracking RMS [rad/s] below which two runs count as tracking alike whatever their ratio: solver noise,
#: under 1e-5 of the smallest set-point (13 rad/s). The converged scheme on its own 2-DOF model tracks within
#: 5.5e-7–7.9e-6 rad/s, the iteration within 6.5e-9–7.1e-6 (measured 2026-12-17).
TRACKING_FLOOR = 1e-4
BOUNDS = {"ssi": 0.02, "stick_fraction": 0.01, "tracking_rms": 0.10}
STICK_SLIP = 0.15


def study_text(scheme: str) -> str:
    """The fidelity study's plants and scenarios with its NMPC controllers, all at ``scheme``."""
    text = FIDELITY.read_text()
    head = text.split("[[controllers]]")[0].replace('name = "fidelity"', f'name = "nmpc-quality-{scheme}"', 1)
    designs = [c.get("design") for c in tomllib.loads(text)["controllers"] if c["name"] == "nmpc"]
    tables = [f'[[controllers]]\nname = "nmpc"\n' + (f'design = "{d}"\n' if d else "")
              + f'set = {{ "scheme" = "{scheme}" }}\n' for d in designs]
    return head + "\n".join(tables)


def agree(a: dict, b: dict) -> bool:
    """Whether two runs' metrics agree within :data:`BOUNDS`."""
    if not (a["ssi"] == b["ssi"] or abs(a["ssi"] - b["ssi"]) <= BOUNDS["ssi"]):
        return False
    if abs(a["stick_fraction"] - b["stick_fraction"]) > BOUNDS["stick_fraction"]:
        return False
    ta, tb = a["tracking_rms"], b["tracking_rms"]
    return max(ta, tb) < TRACKING_FLOOR or abs(ta - tb) <= BOUNDS["tracking_rms"] * ta


def _rows(out: Path) -> dict:
    frame = study.collect(out)
    return {(r["design"], r["plant"], r["scenario"]): r for r in frame.to_dict("records")}


def table(converged: dict, rti: dict) -> str:
    """The Markdown table of the comparison, and the counts under it."""
    lines = ["| designed on | run on | scenario | ssi: converged / rti | stick fraction | tracking RMS [rad/s] "
             "| steady failures | within bounds |", "|---|---|---|---:|---:|---:|---:|:---:|"]
    within = same = 0
    for key in sorted(converged):
        a, b = converged[key], rti[key]
        ok, verdict = agree(a, b), (a["ssi"] >= STICK_SLIP) == (b["ssi"] >= STICK_SLIP)
        within, same = within + ok, same + verdict
        mark = "yes" if ok else "no (same verdict)" if verdict else "no (the verdict differs)"
        cells = " | ".join(f"{a[k]:.3f} / {b[k]:.3f}" for k in ("ssi", "stick_fraction", "tracking_rms"))
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {cells} | "
                     f"{a['nmpc_failures']:.0f} / {b['nmpc_failures']:.0f} | {mark} |")
    lines.append(f"\n{within} of {len(converged)} within the bounds; {same} of {len(converged)} with the same verdict.")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="reports/nmpc_quality")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for scheme in SCHEMES:
        path = out / f"{scheme}.toml"
        path.write_text(study_text(scheme))
        study.run(study.load(path), out / scheme, jobs=args.jobs,
                  command=f"python studies/nmpc_quality.py --out {args.out}")
        results[scheme] = _rows(out / scheme)
    if any(math.isnan(r["ssi"]) for rows in results.values() for r in rows.values()):
        raise SystemExit(f"a case failed: see {out}/*/report.md")
    text = (f"The real-time iteration against the converged scheme, every NMPC case of {FIDELITY.name} "
            f"(`python studies/nmpc_quality.py --out {args.out}`; converged / rti in each cell)\n\n")
    (out / "nmpc_quality.md").write_text(text + table(results["converged"], results["rti"]))
    print(table(results["converged"], results["rti"]), end="")
    print(f"table in {out / 'nmpc_quality.md'}")


if __name__ == "__main__":
    main()
