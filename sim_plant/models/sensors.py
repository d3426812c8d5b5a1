"""Sensor models for the simulated vehicle: band-limited (first-order Gauss-Markov) or white
Gaussian noise, a constant bias per channel, deterministic for a given seed (numpy PCG64), and a
freeze fault.

Channels, in Measurement order after t: x, z [m], theta [rad], u, w [m/s], q [rad/s].

**Why band-limited.** The autopilot of a REMUS-class vehicle does not read raw sensors at the
control rate: it reads the output of the navigation suite, an INS/DVL filter (position,
velocity), a pressure sensor with its smoothing (depth) and an AHRS (pitch, pitch rate). Their
errors are coloured: slow for the dead-reckoned position, a fraction of a second to a second for
the filtered depth, pitch and velocity, and only the gyro rate, behind the AHRS output filter, is
close to wide-band. White noise of the same one-sigma at 200 Hz puts its power up to 100 Hz,
where no such navigation output has any; it overstates the fin activity noise causes. The
default model (``kind="gauss-markov"``) is therefore the first-order Gauss-Markov process per
channel, the usual error model of aided-navigation filters,

    e_{k+1} = a e_k + sqrt(1 - a^2) sigma n_k,   a = exp(-h / tau),   n_k ~ N(0, 1),

started from its stationary distribution (e_0 ~ N(0, sigma^2)), so that its standard deviation is
sigma at every sample and its autocorrelation exp(-|j| h / tau) at lag j. The white model
(``kind="white"``: e_k = sigma n_k, the model before issue 11) stays available: band-limited
noise must not hide chatter a real vehicle would see with a noisier or faster navigation output
(``--sensor-noise-model white``).

**Values** (:data:`TYPICAL_NOISE_STD`, :data:`TYPICAL_NOISE_TAU_S`; engineering estimates for a
REMUS-100-class suite, not the datasheet of one vehicle):

======== ============ ========= ==========================================================
channel  sigma        tau [s]   why
======== ============ ========= ==========================================================
x        0.05 m       30        INS/DVL dead-reckoned position: the error drifts slowly (a
                                DVL-aided INS loses of the order of 0.1-1 % of the distance
                                travelled between fixes, Kinsey et al. 2006; Paull et al.
                                2014); over a 60 s run a slowly wandering error of a few cm
z        0.02 m       0.5       pressure depth: a strain-gauge or quartz sensor of 0.01-0.1 %
                                of full scale, smoothed by its output filter (about 0.3 Hz)
theta    0.1 deg      1.0       AHRS pitch: the attitude filter's error (accelerometer aiding
                                with a gyro integrating between) varies over about a second
u, w     0.01 m/s     0.5       DVL-aided velocity: DVL pings at a few Hz (bottom track of a
                                1200 kHz DVL: a few mm/s per ping), blended by the INS filter
q        0.1 deg/s    0.03      gyro rate: the most wide-band output, behind the AHRS output
                                filter (a first-order 5 Hz low-pass, tau = 1 / (2 pi 5 Hz))
======== ============ ========= ==========================================================

The sigmas are those of the white model before (so ``--sensor-noise S`` scales the same
magnitudes); they sit at the conservative end of the sources. Sources: J. C. Kinsey, R. M.
Eustice, L. L. Whitcomb, "A survey of underwater vehicle navigation: recent advances and new
challenges", IFAC MCMC 2006 (DVL, INS, pressure-depth and attitude sensor performance); L.
Paull, S. Saeedi, M. Seto, H. Li, "AUV navigation and localization: a review", IEEE J. Oceanic
Eng. 39(1), 2014 (INS/DVL dead-reckoning error growth); O. Hegrenaes, O. Hallingstad,
"Model-aided INS with sea current estimation for robust underwater navigation", IEEE J. Oceanic
Eng. 36(2), 2011 (slowly varying navigation error states modelled as first-order Gauss-Markov
processes in the INS/DVL filter). The correlation times are stated estimates of the filters'
bandwidths, not measured on a vehicle; change them here (and in docs) when a vehicle's
navigation logs give better ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.core import Measurement

from ..scenario import SENSOR_NOISE_MODELS

__all__ = ["SensorModel", "TYPICAL_NOISE_STD", "TYPICAL_NOISE_TAU_S", "NOISE_MODELS",
           "SensorStream", "CHANNELS"]

#: the measurement channels after t, in Measurement order (names of freeze_channels)
CHANNELS = ("x", "z", "theta", "u", "w", "q")

#: One-sigma noise of a REMUS-class navigation suite (INS/DVL position, pressure depth, AHRS
#: pitch, DVL velocities, gyro rate): x 0.05 m, z 0.02 m, theta 0.1 deg, u, w 0.01 m/s,
#: q 0.1 deg/s. Scaled by SensorModel.noise_scale. (Module doc: why these values.)
TYPICAL_NOISE_STD = (0.05, 0.02, math.radians(0.1), 0.01, 0.01, math.radians(0.1))
#: Correlation time of each channel's error in the Gauss-Markov model [s]: x 30, z 0.5,
#: theta 1.0, u 0.5, w 0.5, q 0.03. (Module doc: why these values.)
TYPICAL_NOISE_TAU_S = (30.0, 0.5, 1.0, 0.5, 0.5, 0.03)
#: The noise models: "gauss-markov" (band-limited, the default) and "white"
NOISE_MODELS = SENSOR_NOISE_MODELS


@dataclass(frozen=True)
class SensorModel:
    """noise_scale multiplies TYPICAL_NOISE_STD (0 = exact); ``kind`` is the noise model
    ("gauss-markov": first-order Gauss-Markov with TYPICAL_NOISE_TAU_S, the default; "white":
    independent samples); bias is added per channel; freeze_after_s [s] freezes every channel
    at its last value from that time (a sensor fault), or only the channels named in
    ``freeze_channels`` (of :data:`CHANNELS`: e.g. ``("x",)`` the INS/DVL position alone,
    ``("theta", "q")`` the attitude sensor alone); the others stay live."""

    noise_scale: float = 0.0
    bias: tuple[float, float, float, float, float, float] = (0.0,) * 6
    seed: int = 0
    freeze_after_s: float | None = None
    kind: str = "gauss-markov"
    freeze_channels: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise_scale) and 0 <= self.noise_scale <= 1000):
            raise ValueError(f"sensor noise scale {self.noise_scale} not in [0, 1000]")
        if len(self.bias) != 6 or not all(math.isfinite(b) for b in self.bias):
            raise ValueError("sensor bias must be 6 finite numbers")
        if self.kind not in NOISE_MODELS:
            raise ValueError(f"sensor noise model {self.kind!r}: one of "
                             f"{', '.join(NOISE_MODELS)}")
        if self.freeze_channels is not None and (
                not self.freeze_channels or not set(self.freeze_channels) <= set(CHANNELS)):
            raise ValueError(f"freeze_channels {self.freeze_channels!r}: a non-empty subset of "
                             f"{', '.join(CHANNELS)}")

    def stream(self, h: float | None = None) -> SensorStream:
        """A fresh, seeded measurement stream (call once per run). ``h`` [s]: the period of
        the samples (the control period), needed by the Gauss-Markov model (ValueError without
        it when there is noise)."""
        return SensorStream(self, h)


class SensorStream:
    """Applies a SensorModel to successive exact measurements, one call per sample (every
    ``h`` seconds)."""

    def __init__(self, model: SensorModel, h: float | None = None) -> None:
        self.model = model
        self.rng = np.random.Generator(np.random.PCG64(model.seed))
        self.std = np.array(TYPICAL_NOISE_STD) * model.noise_scale
        self.bias = np.array(model.bias)
        self.frozen: Measurement | None = None
        self.h = h
        self.gm = model.kind == "gauss-markov" and model.noise_scale > 0
        #: the Gauss-Markov state (None until the first sample draws it)
        self.err: np.ndarray | None = None
        if self.gm:
            if h is None or not (math.isfinite(h) and h > 0):
                raise ValueError(f"the Gauss-Markov sensor noise needs the sample period h > 0 "
                                 f"[s], got {h}")
            a = np.exp(-h / np.array(TYPICAL_NOISE_TAU_S))
            self.a = a
            self.b = np.sqrt(1.0 - a * a) * self.std

    def __call__(self, m: Measurement) -> Measurement:
        mod = self.model
        if (mod.freeze_after_s is not None and m.t >= mod.freeze_after_s
                and mod.freeze_channels is None):
            if self.frozen is None:
                self.frozen = m
            return self.frozen._replace(t=m.t)
        vals = np.array(m[1:]) + self.bias
        if self.gm:
            n = self.rng.standard_normal(6)
            e = self.err
            # stationary from the first sample: e_0 ~ N(0, sigma^2)
            e = self.std * n if e is None else self.a * e + self.b * n
            self.err = e
            vals = vals + e
        elif mod.noise_scale > 0:
            vals = vals + self.std * self.rng.standard_normal(6)
        out = Measurement(m.t, *map(float, vals))
        if mod.freeze_after_s is not None and m.t >= mod.freeze_after_s:  # some channels only
            if self.frozen is None:
                self.frozen = out
            held = self.frozen
            out = out._replace(**{c: getattr(held, c) for c in mod.freeze_channels})
        return out
