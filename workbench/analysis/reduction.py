"""The reduction report: Hankel singular values, the a-priori bound and measured H∞ errors."""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np

from plants.rom import (STEADY_OUTPUTS, balanced_channels, channel_scales, hankel_singular_values, hankel_tail_bounds,
                        steady_gains)

__all__ = ["CHANNELS", "PHASE_FLOOR", "hinf_error", "reduction_report", "write_reduction"]

#: The output channels whose errors are reported: bit speed and surface torque.
CHANNELS = STEADY_OUTPUTS
#: The Bode figure leaves out the phase where a response is below this fraction of its peak: there the
#: evaluation's round-off (ε times the condition of jω·I − A) is the response.
PHASE_FLOOR = 1e-9


def hinf_error(full: control.StateSpace, rom: control.StateSpace) -> float:
    """‖full − rom‖∞ in per-unit channels (dimensionless; same inputs and outputs)."""
    return float(control.norm(full - rom, p="inf"))


def _siso(sys, output: str, inp: int) -> control.StateSpace:
    i = list(sys.output_labels).index(output)
    return control.ss(sys.A, sys.B[:, [inp]], sys.C[[i], :], sys.D[[i], [inp]])


def reduction_report(rom_plant) -> dict:
    """Everything ``workbench reduce`` prints and writes, as plain data (SI units unless per-unit): per channel
    the H∞ error and norm, and the steady (DC) gains of the full plant and the ROM with their difference per
    unit (times the input's nominal magnitude over the output's, :func:`plants.rom.channel_scales`)."""
    full_plant, balanced_in = rom_plant.full, rom_plant.channels
    full, rom = full_plant.linear_part(), rom_plant.linear_part()
    # The singular values, the bound and the measured per-unit error all in the channels balanced.
    hsv = hankel_singular_values(full_plant, balanced_in)
    unit_full, unit_rom = balanced_channels(full_plant, balanced_in), balanced_channels(rom_plant, balanced_in)
    scales = channel_scales(full_plant, full)
    steady = steady_gains(rom_plant)
    channels = {}
    for output in CHANNELS:
        for j, inp in enumerate(full.input_labels):
            g, r = _siso(full, output, j), _siso(rom, output, j)
            norm = float(control.norm(g, p="inf"))
            err = hinf_error(g, r)
            steady_full, steady_rom, steady_error = steady[f"{inp}->{output}"]
            channels[f"{inp}->{output}"] = {
                "hinf_error": err, "hinf_norm": norm, "relative": err / norm,
                "steady_gain_full": steady_full, "steady_gain_rom": steady_rom, "steady_error_per_unit": steady_error,
            }
    return {
        "plant": full_plant.name,
        "full_order": int(full.nstates),
        "order": rom_plant.order,
        "hankel_singular_values": [float(s) for s in hsv],
        "error_bound_per_unit": rom_plant.error_bound(),
        "channels_balanced": balanced_in,
        "error_hinf_per_unit": hinf_error(unit_full, unit_rom),
        "hinf_norm_per_unit": float(control.norm(unit_full, p="inf")),
        "channels": channels,
        "per_unit_scales": {
            "inputs": dict(zip(full.input_labels, map(float, scales[0]))),
            "outputs": dict(zip(full.output_labels, map(float, scales[1]))),
        },
    }


def write_reduction(rom_plant, report: dict, out_dir: Path) -> list[Path]:
    """``reduction.json``, ``hankel_singular_values.png`` and ``bode.png`` into ``out_dir``."""
    from workbench.plotting import new_figure

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "reduction.json").write_text(json.dumps(report, indent=2))
    hsv = np.array(report["hankel_singular_values"])
    r = report["order"]
    fig, ax = new_figure(figsize=(7, 4))
    ax.semilogy(np.arange(1, len(hsv) + 1), hsv, ".", color="tab:blue", label="Hankel singular values (per unit)")
    tails = hankel_tail_bounds(hsv)
    ax.semilogy(np.arange(1, len(hsv)), tails[:-1], "-", color="tab:red", lw=0.9, label="bound $2\\sum_{i>r}\\sigma_i$")
    ax.axvline(r, color="0.3", ls="--", lw=0.8, label=f"order r = {r}")
    ax.set_xlabel("index / order r")
    ax.set_xlim(0, min(len(hsv), 10 * r + 20))
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "hankel_singular_values.png", dpi=110)

    full, rom = rom_plant.full.linear_part(), rom_plant.linear_part()
    omega = np.logspace(-2, 3, 600)
    inputs = list(full.input_labels)
    fig, axes = new_figure(2 * len(inputs), len(CHANNELS), figsize=(10, 4.2 * len(inputs)), sharex=True)
    for row, inp in enumerate(inputs):
        magnitude, phase = axes[2 * row], axes[2 * row + 1]
        for col, output in enumerate(CHANNELS):
            g, gr = _siso(full, output, row), _siso(rom, output, row)
            for sys, style, label in ((g, "-", f"full ({full.nstates} states)"), (gr, "--", f"ROM ({rom.nstates})")):
                h = np.squeeze(sys(1j * omega))
                degrees = np.degrees(np.unwrap(np.angle(h)))
                degrees[np.abs(h) < PHASE_FLOOR * np.max(np.abs(h))] = np.nan
                magnitude[col].loglog(omega / (2 * np.pi), np.abs(h), style, lw=1.0, label=label)
                phase[col].semilogx(omega / (2 * np.pi), degrees, style, lw=1.0)
            magnitude[col].set_title(f"{inp} → {output}", fontsize=10)
            magnitude[col].grid(alpha=0.3, which="both")
            phase[col].grid(alpha=0.3, which="both")
        magnitude[0].set_ylabel("magnitude [SI]")
        phase[0].set_ylabel("phase [deg]")
    for col in range(len(CHANNELS)):
        axes[-1, col].set_xlabel("frequency [Hz]")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "bode.png", dpi=110)
    return [out_dir / "reduction.json", out_dir / "hankel_singular_values.png", out_dir / "bode.png"]
