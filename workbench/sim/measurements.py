"""What the controller sees: the rig's measurements at its sample instants.

Top-drive speed ``omega_td``, motor torque ``torque_td`` (and ``current`` for a
dc-motor), surface torque ``torque_surface`` from a torque sub, each with
optional seeded Gaussian noise (standard deviation in the channel's SI unit);
optionally ``omega_bit_mwd``, the downhole bit speed from an MWD tool sampled
every ``mwd_period`` [s] and available ``mwd_delay`` [s] later (held between
updates; 0 until the first one arrives) with ``omega_bit_mwd_time``, the time [s] its sample was
taken (NaN until the first arrives), so a consumer fuses each sample once — also a stuck bit's
repeated 0.0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plants.validation import ConfigError, require_nonnegative, require_positive

__all__ = ["MeasurementSpec", "Measurements"]

NOISY_CHANNELS = ("omega_td", "torque_td", "torque_surface", "current", "omega_bit_mwd")


@dataclass(frozen=True)
class MeasurementSpec:
    """noise: {channel: std}; seed; mwd_period and mwd_delay [s] (None: no MWD channel)."""

    noise: dict = field(default_factory=dict)
    seed: int = 0
    mwd_period: float | None = None
    mwd_delay: float = 0.0

    def __post_init__(self) -> None:
        for channel, std in self.noise.items():
            if channel not in NOISY_CHANNELS:
                raise ConfigError(f"measurement.noise.{channel}: unknown channel; valid: {', '.join(NOISY_CHANNELS)}")
            require_nonnegative(f"measurement.noise.{channel}", std)
        if self.mwd_period is not None:
            require_positive("measurement.mwd_period", self.mwd_period)
        require_nonnegative("measurement.mwd_delay", self.mwd_delay)
        if self.mwd_period is None and (self.mwd_delay != 0.0 or "omega_bit_mwd" in self.noise):
            key, value = (("mwd_delay", self.mwd_delay) if self.mwd_delay != 0.0
                          else ("noise.omega_bit_mwd", self.noise["omega_bit_mwd"]))
            raise ConfigError(f"measurement.{key} = {value!r}: there is no MWD channel without measurement.mwd_period; "
                              "expected an mwd_period [s]")

    def check_plant(self, plant) -> None:
        """Refuse noise on the motor current of ``plant`` if its top drive has none (a torque or speed source,
        not a dc-motor), where it would otherwise be dropped."""
        if "current" in self.noise and plant.top_drive.kind != "dc-motor":
            raise ConfigError(f"measurement.noise.current: plant {plant.name!r} has no motor current (top_drive.kind = "
                              f"{plant.top_drive.kind!r}, not a dc-motor); expected noise on omega_td, torque_td or "
                              "torque_surface")


class Measurements:
    """Turns the plant's outputs at a sample into the controller's measurements."""

    def __init__(self, spec: MeasurementSpec, dt: float):
        self.spec, self.dt = spec, dt
        if spec.mwd_period is not None:
            for name, value in (("mwd_period", spec.mwd_period), ("mwd_delay", spec.mwd_delay)):
                if abs(round(value / dt) * dt - value) > 1e-9 * max(value, dt):
                    raise ConfigError(f"measurement.{name} = {value!r}: expected a multiple of the controller dt = {dt!r} s")
        self.reset()

    def reset(self) -> None:
        """Restart the noise generator from its seed and empty the MWD delay line."""
        self.rng = np.random.default_rng(self.spec.seed)
        self.history: dict[int, float] = {}
        self.mwd_value = 0.0
        self.mwd_time = float("nan")

    def noise_plan(self, channels) -> list[tuple[str, float]]:
        """(channel, standard deviation) of the noisy channels among ``channels``, in the order they draw from
        the generator: one standard normal each per sample."""
        return [(c, std) for c, std in self.spec.noise.items() if std > 0.0 and c in channels]

    def __call__(self, k: int, outputs: dict) -> dict:
        """Measurements at sample k (time k·dt) from the plant's outputs there."""
        y = dict(outputs)
        spec = self.spec
        if spec.mwd_period is not None:
            self.history[k] = outputs["omega_bit"]
            period, delay = round(spec.mwd_period / self.dt), round(spec.mwd_delay / self.dt)
            newest = (k - delay) // period * period  # the latest MWD sample that has arrived
            if k - delay >= 0 and newest in self.history:
                self.mwd_value, self.mwd_time = self.history[newest], newest * self.dt
            y["omega_bit_mwd"] = self.mwd_value
            y["omega_bit_mwd_time"] = self.mwd_time
            for old in [i for i in self.history if i < newest]:
                del self.history[old]
        for channel, std in self.noise_plan(y):
            y[channel] = y[channel] + std * float(self.rng.standard_normal())
        return y
