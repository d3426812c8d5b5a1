"""Sensor models for the simulated vehicle: white Gaussian noise and constant bias per channel,
deterministic for a given seed (numpy PCG64), and a freeze fault.

Channels, in Measurement order after t: x, z [m], theta [rad], u, w [m/s], q [rad/s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.core import Measurement

__all__ = ["SensorModel", "TYPICAL_NOISE_STD", "SensorStream"]

#: One-sigma noise of a REMUS-class navigation suite (INS/DVL position, pressure depth, AHRS
#: pitch, DVL velocities, gyro rate): x 0.05 m, z 0.02 m, theta 0.1 deg, u, w 0.01 m/s,
#: q 0.1 deg/s. Scaled by SensorModel.noise_scale.
TYPICAL_NOISE_STD = (0.05, 0.02, math.radians(0.1), 0.01, 0.01, math.radians(0.1))


@dataclass(frozen=True)
class SensorModel:
    """noise_scale multiplies TYPICAL_NOISE_STD (0 = exact); bias is added per channel;
    freeze_after_s freezes every channel at its last value from that time (a sensor fault)."""

    noise_scale: float = 0.0
    bias: tuple[float, float, float, float, float, float] = (0.0,) * 6
    seed: int = 0
    freeze_after_s: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise_scale) and 0 <= self.noise_scale <= 1000):
            raise ValueError(f"sensor noise scale {self.noise_scale} not in [0, 1000]")
        if len(self.bias) != 6 or not all(math.isfinite(b) for b in self.bias):
            raise ValueError("sensor bias must be 6 finite numbers")

    def stream(self) -> SensorStream:
        """A fresh, seeded measurement stream (call once per run)."""
        return SensorStream(self)


class SensorStream:
    """Applies a SensorModel to successive exact measurements."""

    def __init__(self, model: SensorModel) -> None:
        self.model = model
        self.rng = np.random.Generator(np.random.PCG64(model.seed))
        self.std = np.array(TYPICAL_NOISE_STD) * model.noise_scale
        self.bias = np.array(model.bias)
        self.frozen: Measurement | None = None

    def __call__(self, m: Measurement) -> Measurement:
        mod = self.model
        if mod.freeze_after_s is not None and m.t >= mod.freeze_after_s:
            if self.frozen is None:
                self.frozen = m
            return self.frozen._replace(t=m.t)
        vals = np.array(m[1:]) + self.bias
        if mod.noise_scale > 0:
            vals = vals + self.std * self.rng.standard_normal(6)
        out = Measurement(m.t, *map(float, vals))
        return out
