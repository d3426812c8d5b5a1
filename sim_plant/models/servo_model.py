"""The simulated fin servo's model: its configuration, faults and state machine, advanced on the
time it is given (pure: no bus, no clock). Both servo nodes (:mod:`sim_plant.processes.servo_node`, the DBC
profile, and :mod:`sim_plant.processes.servo_dronecan`) and the in-process chains
(:mod:`sim_plant.models.servo_chain`) fly it; the fin's law, its states and its faults are described in
:mod:`sim_plant.processes.servo_node`'s docstring.

A module of its own so that the two nodes share it without importing each other (no import
circle: tests/house/test_import_graph.py); :mod:`sim_plant.processes.servo_node` re-exports every name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["Fault", "ServoConfig", "ServoModel", "parse_fault", "FAULT_KINDS", "STATE_DISABLED",
           "STATE_ENABLED", "STATE_SAFE", "STATE_TIMEOUT", "OVERCURRENT_BIT", "PROTECT_TIME_S",
           "PAIRS", "faults_of"]

STATE_DISABLED, STATE_ENABLED, STATE_SAFE, STATE_TIMEOUT = 0, 1, 2, 3
FAULT_KINDS = {"stuck": None, "offset": 5.0, "slow": 5.0, "silent": None, "jam": 20.0}
#: the fault bit each kind reports (``jam``: a stuck fin, FAULT_STUCK)
_BITS = {"stuck": 0x01, "jam": 0x01, "offset": 0x02, "slow": 0x08}
#: the fin pairs a fault can hit (``Fault.pair``): the elevator pair (a 2-D vehicle's only one)
#: and the rudder pair of a 3-D vehicle (issue 24)
PAIRS = ("elevator", "rudder")
OVERCURRENT_BIT = 0x04
PROTECT_TIME_S = 0.5


@dataclass(frozen=True)
class Fault:
    """One servo fault: ``kind`` (FAULT_KINDS), its ``value`` (offset, jam [deg]; slow
    [deg/s]), its onset ``t_on`` [s, the servo's time] and the fin ``pair`` it hits (PAIRS;
    a 2-D vehicle has the elevator pair only)."""

    kind: str
    value: float | None = None
    t_on: float = 0.0
    pair: str = "elevator"

    def __post_init__(self) -> None:
        if self.pair not in PAIRS:
            raise ValueError(f"fault {self.kind}: pair {self.pair!r} is not one of "
                             f"{', '.join(PAIRS)}")


def faults_of(faults: tuple, pair: str) -> tuple[Fault, ...]:
    """The :class:`Fault` items of ``faults`` that hit ``pair`` (other objects skipped)."""
    return tuple(f for f in faults if isinstance(f, Fault) and f.pair == pair)


def parse_fault(text: str) -> Fault:
    """``[PAIR:]KIND[=VALUE][@T]`` -> Fault (PAIR elevator, the default, or rudder). Raises
    ValueError."""
    pair = "elevator"
    head, colon, rest = text.partition(":")
    if colon:
        pair, text = head.strip().lower(), rest
        if pair not in PAIRS:
            raise ValueError(f"unknown fin pair {pair!r} ({', '.join(PAIRS)})")
    spec, _, at = text.partition("@")
    kind, _, val = spec.partition("=")
    kind = kind.strip().lower()
    if kind not in FAULT_KINDS:
        raise ValueError(f"unknown fault {kind!r} (stuck, offset[=DEG], slow[=DEG_PER_S], "
                         "silent, jam[=DEG])")
    value = FAULT_KINDS[kind]
    if val:
        if value is None:
            raise ValueError(f"fault {kind} takes no value")
        value = float(val)
    t_on = float(at) if at else 0.0
    for name, v in (("value", value), ("time", t_on)):
        if v is not None and not math.isfinite(v):
            raise ValueError(f"fault {kind}: {name} {v} is not finite")
    if t_on < 0:
        raise ValueError(f"fault {kind}: time {t_on} is negative")
    if kind == "slow" and not value > 0:  # type: ignore[operator]
        raise ValueError("fault slow: the rate must be positive")
    if kind == "jam" and not abs(value) <= 180.0:  # type: ignore[arg-type]
        raise ValueError("fault jam: the angle must be within +-180 deg")
    return Fault(kind, value, t_on, pair)


@dataclass(frozen=True)
class ServoConfig:
    lambda_s: float = 0.1
    limit_deg: float = 30.0
    rate_limit_dps: float = math.inf
    cmd_timeout_s: float = 0.2
    safe_angle_deg: float = 0.0
    report_faults: bool = False
    #: the fin angle of the SAFE state latched on a second commander [deg] (``--conflict-angle``;
    #: +5 deg: with it held and no control the vehicle climbs to the surface from the Case I and
    #: Case II starts without looping, docs/can-security.md)
    conflict_angle_deg: float = 5.0
    #: what a second commander does (``--on-conflict``): "safe" latches the SAFE state (every
    #: command ignored, the fin to ``conflict_angle_deg``, until a power cycle); "refuse" only
    #: refuses the conflicting frames (the command guard alone; a bench servo)
    on_conflict: str = "safe"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lambda_s) and self.lambda_s >= 0):
            raise ValueError("lambda must be finite and >= 0")
        if not (math.isfinite(self.limit_deg) and 0 < self.limit_deg <= 180):
            raise ValueError("limit must be in (0, 180] deg")
        if not self.rate_limit_dps > 0:
            raise ValueError("rate limit must be positive")
        if not (math.isfinite(self.cmd_timeout_s) and self.cmd_timeout_s > 0):
            raise ValueError("command timeout must be positive")
        if not (math.isfinite(self.safe_angle_deg) and abs(self.safe_angle_deg) <= self.limit_deg):
            raise ValueError("safe angle must be within the limit")
        if not (math.isfinite(self.conflict_angle_deg)
                and abs(self.conflict_angle_deg) <= self.limit_deg):
            raise ValueError("conflict angle must be within the limit")
        if self.on_conflict not in ("safe", "refuse"):
            raise ValueError(f"on-conflict must be safe or refuse, got {self.on_conflict!r}")


def _move(x: float, c: float, dt: float, lam: float, rate: float) -> float:
    """Exact solution of x_dot = clip((c - x) / lam, -rate, rate) over dt from x."""
    e = c - x
    if e == 0.0 or dt <= 0.0:
        return x
    s = 1.0 if e > 0 else -1.0
    if lam <= 0.0:
        if math.isinf(rate):
            return c
        return c if abs(e) <= rate * dt else x + s * rate * dt
    if not math.isinf(rate) and abs(e) > rate * lam:
        t1 = (abs(e) - rate * lam) / rate
        if dt <= t1:
            return x + s * rate * dt
        dt -= t1
        e = s * rate * lam
    return c - e * math.exp(-dt / lam)


@dataclass
class ServoModel:
    """The servo's fin and state machine, advanced on the time it is given (pure)."""

    cfg: ServoConfig = field(default_factory=ServoConfig)
    faults: tuple[Fault, ...] = ()

    def __post_init__(self) -> None:
        self.t = 0.0
        self.x = 0.0  # fin angle [deg]
        self.state = STATE_DISABLED
        self.cmd = 0.0  # last valid command, clipped [deg]
        self.t_cmd: float | None = None
        self.disabled_since_safe = False
        self.oc_since: float | None = None
        self.speed = 0.0  # |mean rate| over the last segment [deg/s]
        self.armed = False  # a command with ENABLE = 1 was taken (ownership binds from here)
        #: SAFE latched on a second commander: (model time [s], reason) or None
        self.conflict_safe: tuple[float, str] | None = None

    def shift_faults(self, dt: float) -> None:
        self.faults = tuple(Fault(f.kind, f.value, f.t_on + dt, f.pair) for f in self.faults)

    def fault(self, kind: str, t: float | None = None) -> Fault | None:
        t = self.t if t is None else t
        for f in self.faults:
            if f.kind == kind and f.t_on <= t + 1e-12:
                return f
        return None

    def _clip(self, v: float) -> float:
        lim = self.cfg.limit_deg
        return lim if v > lim else (-lim if v < -lim else v)

    def target(self) -> float | None:
        """The angle the drive is steering to (None: drive off)."""
        if self.conflict_safe is not None:
            base = self.cfg.conflict_angle_deg
        elif self.state == STATE_ENABLED:
            base = self.cmd
        elif self.state == STATE_TIMEOUT:
            base = self.cfg.safe_angle_deg
        else:
            return None
        off = self.fault("offset")
        return self._clip(base + (off.value if off else 0.0))  # type: ignore[operator]

    def tracked(self) -> float:
        """TRACKED_CMD: what the servo believes it tracks (its offset fault is unknown to it)."""
        if self.conflict_safe is not None:
            return self.cfg.conflict_angle_deg
        if self.state == STATE_ENABLED:
            return self._clip(self.cmd)
        if self.state == STATE_TIMEOUT:
            return self.cfg.safe_angle_deg
        return self.x

    def _stuck(self) -> bool:
        """The fin does not follow its drive (``stuck``, or ``jam`` once the fin is there)."""
        return self.fault("stuck") is not None or self.fault("jam") is not None

    def overcurrent(self) -> bool:
        c = self.target()
        return self._stuck() and c is not None and abs(c - self.x) > 1.0

    def fault_bits(self) -> int:
        if not self.cfg.report_faults:
            return 0
        bits = 0
        for kind, bit in _BITS.items():
            if self.fault(kind):
                bits |= bit
        if self.overcurrent():
            bits |= OVERCURRENT_BIT
        return bits | (0x80 if bits else 0)

    def current_a(self) -> float:
        if self.overcurrent():
            return 8.0
        return min(12.75, 0.3 + 0.02 * self.speed)

    def _segment(self, t_to: float) -> None:
        dt = t_to - self.t
        c = self.target()
        jam = self.fault("jam")
        if jam is not None:  # a runaway to the jam angle (the servo's own lag), held there
            x1 = _move(self.x, self._clip(float(jam.value or 0.0)), dt, self.cfg.lambda_s,
                       self.cfg.rate_limit_dps)
            self.speed = abs(x1 - self.x) / dt if dt > 0 else 0.0
            self.x = x1
        elif c is not None and self.fault("stuck") is None:
            rate = self.cfg.rate_limit_dps
            slow = self.fault("slow")
            if slow is not None:
                rate = min(rate, slow.value)  # type: ignore[type-var]
            x1 = _move(self.x, c, dt, self.cfg.lambda_s, rate)
            self.speed = abs(x1 - self.x) / dt if dt > 0 else 0.0
            self.x = x1
        else:
            self.speed = 0.0
        self.t = t_to

    def _events(self) -> None:
        if (self.state == STATE_ENABLED and self.t_cmd is not None
                and self.t >= self.t_cmd + self.cfg.cmd_timeout_s - 1e-12):
            self.state = STATE_TIMEOUT
        if self.cfg.report_faults and self.state in (STATE_ENABLED, STATE_TIMEOUT):
            if self.overcurrent():
                if self.oc_since is None:
                    self.oc_since = self.t
                elif self.t - self.oc_since >= PROTECT_TIME_S - 1e-12:
                    self.state = STATE_SAFE
                    self.disabled_since_safe = False
                    self.oc_since = None
            else:
                self.oc_since = None

    def advance(self, t_to: float) -> None:
        """Integrate to t_to, splitting at the command timeout and at fault onsets."""
        while self.t < t_to - 1e-12:
            t_next = t_to
            if self.state == STATE_ENABLED and self.t_cmd is not None:
                te = self.t_cmd + self.cfg.cmd_timeout_s
                if self.t < te < t_next:
                    t_next = te
            for f in self.faults:
                if self.t < f.t_on < t_next:
                    t_next = f.t_on
            self._segment(t_next)
            self._events()
        self._events()

    def command(self, t: float, angle_deg: float, enable: bool) -> None:
        """A valid command received at time t (>= self.t); ignored (the model only advanced)
        once SAFE is latched on a conflict."""
        self.advance(t)
        if self.conflict_safe is not None:
            return
        if enable:
            self.armed = True
        if not enable:
            self.state = STATE_DISABLED
            self.disabled_since_safe = True
        elif self.state != STATE_SAFE or self.disabled_since_safe:
            self.state = STATE_ENABLED
        self.cmd = self._clip(angle_deg)
        self.t_cmd = t
        self.oc_since = None if self.state != STATE_ENABLED else self.oc_since


    def latch_conflict(self, t: float, reason: str) -> bool:
        """A second commander at time t [s]: latch SAFE (STATE_SAFE, the fin driven to the
        conflict angle, every later command ignored; only a power cycle, a new model, clears
        it). Only once armed (an ENABLE = 1 command taken) and with ``on_conflict`` "safe";
        True when it latched now."""
        if self.conflict_safe is not None or not self.armed or self.cfg.on_conflict != "safe":
            return False
        self.advance(max(t, self.t))
        self.conflict_safe = (self.t, reason)
        self.state = STATE_SAFE
        self.oc_since = None
        return True
