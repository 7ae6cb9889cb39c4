"""What every plant file shares, lumped or distributed: the keys of its common tables and the top drive's check."""

from __future__ import annotations

from plants.validation import check_keys

__all__ = ["DC_KEYS", "COMMON_TABLES", "check_top_drive"]

#: The dc-motor top drive's extra keys in ``[top_drive]``.
DC_KEYS = ("inductance", "resistance", "motor_constant", "gear_ratio")
#: (required, optional) keys of the ``[bit]`` and ``[friction]`` tables.
COMMON_TABLES = {
    "bit": (("inertia", "damping", "radius"), ()),
    "friction": (("mu_static", "mu_coulomb", "stribeck_decay"), ("velocity_threshold",)),
}


def check_top_drive(where: str, td) -> None:
    """Check ``[top_drive]``'s keys (``where`` names the file): kind, inertia, damping, and the dc-motor's."""
    dc = isinstance(td, dict) and td.get("kind") == "dc-motor"
    check_keys(f"{where} [top_drive]", td, ("kind", "inertia", "damping") + (DC_KEYS if dc else ()), ())
