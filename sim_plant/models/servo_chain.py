"""The CAN servo path in one process: the frames the autopilot, the servo and the plant
exchange over CAN in lockstep, encoded and decoded by the same codec, without a bus.

``auv-sim run --servo`` uses it so the in-process simulator applies the same quantisation
(0.01 deg), the same servo model (``sim_plant.models.servo_model.ServoModel``) and the same command
acceptance (``sim_plant.processes.servo_guard.CommandGuard``, through ``ServoNode.handle_lockstep``) as
the chain plant -> MAVLink -> autopilot -> CAN -> servo -> CAN -> plant, step for step.

Bus faults by composition: ``faults`` may hold, beside the servo's own
:class:`~sim_plant.models.servo_model.Fault` items, :class:`~sim_plant.processes.harness.faults.CanSpoof` items
(``RunSpec.servo_faults`` passes them through): forged frames put on the in-process bus at a
given step, seen by the servo and by the autopilot's link as a second sender's frames.
"""

from __future__ import annotations

import math

import can

from autopilot.runtime import servo_codec as sc
from autopilot.runtime.servo_link import ServoLink

from ..processes.servo_node import ServoNode
from .servo_model import Fault, ServoConfig, ServoModel, faults_of

__all__ = ["ServoChain", "DronecanChain"]


class _Wire:
    """The in-process bus: what the servo node sends is collected for the links."""

    def __init__(self) -> None:
        self.sent: list[can.Message] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)


class ServoChain:
    """Autopilot's ServoLink -> FIN_CMD -> servo node -> FIN_STATUS -> plant's ServoLink.

    Args:
        cfg: the servo's configuration.
        period_s: the control period h [s].
        faults: servo faults (:class:`Fault`) and bus spoofing (objects with a
            ``frames(k, link, h, sent) -> list[can.Message]`` method, e.g.
            :class:`sim_plant.processes.harness.faults.CanSpoof`), in any order.
        key: the CAN authentication key (docs/can-security.md), or None.
        rudder: a 3-D vehicle (issue 24): the rudder pair's servo configuration (its own
            model, RUD_CMD / RUD_STATUS; the faults whose ``pair`` is "rudder" hit it;
            :meth:`step_pair`); None: the elevator pair alone.
    """

    def __init__(self, cfg: ServoConfig, period_s: float, faults: tuple = (),
                 key: bytes | None = None, rudder: ServoConfig | None = None) -> None:
        self.h = period_s
        self.spoofs = tuple(f for f in faults if not isinstance(f, Fault))
        for f in self.spoofs:
            if not callable(getattr(f, "frames", None)):
                raise TypeError(f"not a servo fault or a CAN spoof: {f!r}")
        two = rudder is not None
        self.autopilot = ServoLink(None, lockstep=True, key=key, rudder=two)  # encodes, no bus
        self.wire = _Wire()
        self.model = ServoModel(cfg, faults_of(faults, "elevator"))
        self.rudder_model = ServoModel(rudder, faults_of(faults, "rudder")) if two else None
        self.node = ServoNode(self.wire, self.model, period_s=period_s, lockstep=True, key=key,
                              rudder_model=self.rudder_model)
        self.plant = ServoLink(None, lockstep=True, key=key, rudder=two)  # reads the servo
        self.forged = 0
        self.sent: dict[int, bytes] = {}  # the genuine FIN_CMD bytes of the last 64 steps

    @property
    def servo_rx(self) -> sc.Decoder:
        """The servo's decoder (its refusal counters)."""
        return self.node.decoder

    def _to_servo(self, msg: can.Message, t: float) -> None:
        self.node.handle_lockstep(msg, t)

    def step(self, k: int, delta_c_rad: float) -> float | None:
        """The command of step k goes out; the fin angle at t_{k+1} [rad] as the plant reads it
        (None if the servo's status was refused or suppressed, as a silent servo's is, or did
        not come: the genuine command refused)."""
        t = k * self.h
        self.wire.sent.clear()
        for m in (m for s in self.spoofs for m in s.frames(k, self.autopilot, self.h,
                                                            self.sent)):
            self.forged += 1  # a second sender's frame: the servo and the autopilot see it
            self._to_servo(m, t)
            self.autopilot.handle(m, t)
        self.autopilot.send_command(delta_c_rad, t, step=k)
        self.sent[k] = bytes(self.autopilot.last_frame.data)
        self.sent.pop(k - 64, None)
        self._to_servo(self.autopilot.last_frame, t)
        if self.autopilot.last_auth_frame is not None:
            self._to_servo(self.autopilot.last_auth_frame, t)
        got = None
        want = (k + 1) & 0xFF
        t1 = (k + 1) * self.h
        for frame in self.wire.sent:
            obj = self.plant.handle(frame, t1)
            self.autopilot.handle(frame, t1)  # the autopilot reads the bus too
            if type(obj) is sc.Status and obj.step_lsb == want:
                got = obj
        return None if got is None else math.radians(got.meas_deg)

    def step_pair(self, k: int, elev_rad: float, rudder_rad: float
                  ) -> tuple[float | None, float | None]:
        """A two-pair step k: FIN_CMD and RUD_CMD out (each with its authenticator with a
        key); the (elevator, rudder) angles at t_{k+1} [rad] as the plant reads them, None for
        a status that did not come (a silent or refused one)."""
        if self.rudder_model is None:
            return self.step(k, elev_rad), None
        t = k * self.h
        self.wire.sent.clear()
        for m in (m for s in self.spoofs for m in s.frames(k, self.autopilot, self.h,
                                                            self.sent)):
            self.forged += 1
            self._to_servo(m, t)
            self.autopilot.handle(m, t)
        ap = self.autopilot
        ap.send_pair(elev_rad, rudder_rad, t, step=k)
        self.sent[k] = bytes(ap.last_frame.data)
        self.sent.pop(k - 64, None)
        for m in (ap.last_frame, ap.last_auth_frame if ap.signer else None,
                  ap.last_rudder_frame, ap.last_rudder_auth_frame):
            if m is not None:
                self._to_servo(m, t)
        want = (k + 1) & 0xFF
        t1 = (k + 1) * self.h
        got: dict[type, sc.Status] = {}
        for frame in self.wire.sent:
            obj = self.plant.handle(frame, t1)
            ap.handle(frame, t1)
            if isinstance(obj, sc.Status) and obj.step_lsb == want:
                got[type(obj)] = obj
        e, r = got.get(sc.Status), got.get(sc.RudderStatus)
        return (None if e is None else math.radians(e.meas_deg),
                None if r is None else math.radians(r.meas_deg))


class DronecanChain:
    """The DroneCAN profile's chain in one process (docs/dronecan.md): the autopilot's
    DronecanLink -> ArrayCommand -> DronecanServoNode -> NodeStatus, Status -> the plant's
    reader link, with the float16 rounding of both directions and the lockstep transfer-id
    convention, as ``auv-sil --servo --servo-protocol dronecan`` runs it over CAN.

    Args:
        cfg: the servo's configuration; period_s: the control period h [s].
        faults: servo faults (:class:`Fault`) and bus spoofing (objects with a
            ``frames(k, link, h, sent) -> list[can.Message]`` method, e.g.
            :class:`sim_plant.processes.harness.faults.DronecanSpoof`): forged frames put on the bus
            before the genuine ArrayCommand of a step, seen by the servo and the autopilot's
            link (not by the plant: the plant is the fin itself, which only the servo moves).
        params: the autopilot's parameters (DC_NODE_ID, DC_SRV_NODE_ID, DC_ACT_ID,
            DC_CMD_TYPE, DC_CMD_SCALE_DEG).
        servo_command_type, servo_unitless_deg: the command type and UNITLESS scale [deg] the
            servo is configured for (None: the autopilot's, as auv-sil configures auv-servo;
            another value: a mismatched servo).
        rudder: a 3-D vehicle: the rudder pair's servo configuration (actuator DC_ACT_ID_R of
            the same node, its own model; the faults whose ``pair`` is "rudder");
            :meth:`step_pair`. None: the elevator pair alone.
    """

    def __init__(self, cfg: ServoConfig, period_s: float, faults: tuple = (),
                 params=None, servo_command_type: int | None = None,
                 servo_unitless_deg: float | None = None,
                 rudder: ServoConfig | None = None) -> None:
        from autopilot.params import Params
        from autopilot.runtime.dronecan_codec import ActuatorStatus
        from autopilot.runtime.dronecan_link import DronecanLink

        from ..processes.servo_dronecan import DronecanServoNode

        self.spoofs = tuple(f for f in faults if not isinstance(f, Fault))
        for f in self.spoofs:
            if not callable(getattr(f, "frames", None)):
                raise TypeError(f"not a servo fault or a CAN spoof: {f!r}")
        self.forged = 0
        p = params if params is not None else Params()
        self.h = period_s
        ids = dict(servo_node_id=int(p.dc_srv_node_id), actuator_id=int(p.dc_act_id))
        typ, scale = int(p.dc_cmd_type), float(p.dc_cmd_scale_deg)
        rud_id = int(p.dc_act_id_r) if rudder is not None else None
        self.autopilot = DronecanLink(None, lockstep=True, node_id=int(p.dc_node_id),
                                      command_type=typ, unitless_deg=scale,
                                      rudder_actuator_id=rud_id, **ids)
        self.wire = _Wire()
        self.model = ServoModel(cfg, faults_of(faults, "elevator"))
        self.rudder_model = ServoModel(rudder, faults_of(faults, "rudder")) \
            if rudder is not None else None
        self.node = DronecanServoNode(
            self.wire, self.model, period_s=period_s, lockstep=True,
            node_id=ids["servo_node_id"], actuator_id=ids["actuator_id"],
            command_type=typ if servo_command_type is None else servo_command_type,
            unitless_deg=scale if servo_unitless_deg is None else servo_unitless_deg,
            rudder_actuator_id=rud_id, rudder_model=self.rudder_model)
        self.plant = DronecanLink(None, lockstep=True, reader=True, node_id=int(p.dc_node_id),
                                  rudder_actuator_id=rud_id, **ids)
        self._status = ActuatorStatus  # (pydronecan imported only for this profile)

    def step(self, k: int, delta_c_rad: float) -> float | None:
        """The command of step k goes out; the fin angle at t_{k+1} [rad] as the plant reads
        it (None if the servo's Status did not come: a silent servo)."""
        t = k * self.h
        self.wire.sent.clear()
        for m in (m for s in self.spoofs for m in s.frames(k, self.autopilot, self.h, {})):
            self.forged += 1  # a second sender's frame: the servo and the autopilot see it
            self.node.handle_lockstep(m, t)
            self.autopilot.handle(m, t)
        self.autopilot.send_command(delta_c_rad, t, step=k)
        for m in self.autopilot.last_frames:
            self.node.handle_lockstep(m, t)
        got = None
        want = (k + 1) % 32
        t1 = (k + 1) * self.h
        for frame in self.wire.sent:
            obj = self.plant.handle(frame, t1)
            self.autopilot.handle(frame, t1)  # the autopilot reads the bus too
            if isinstance(obj, self._status) and obj.transfer_id == want \
                    and obj.actuator_id == self.plant.actuator_id:
                got = obj
        return None if got is None else got.position

    def step_pair(self, k: int, elev_rad: float, rudder_rad: float
                  ) -> tuple[float | None, float | None]:
        """A two-pair step k: one ArrayCommand [elevator, rudder] out; the (elevator, rudder)
        angles at t_{k+1} [rad] as the plant reads them (None: that Status did not come)."""
        if self.rudder_model is None:
            return self.step(k, elev_rad), None
        t = k * self.h
        self.wire.sent.clear()
        for m in (m for s in self.spoofs for m in s.frames(k, self.autopilot, self.h, {})):
            self.forged += 1
            self.node.handle_lockstep(m, t)
            self.autopilot.handle(m, t)
        self.autopilot.send_pair(elev_rad, rudder_rad, t, step=k)
        for m in self.autopilot.last_frames:
            self.node.handle_lockstep(m, t)
        want = (k + 1) % 32
        t1 = (k + 1) * self.h
        got: dict[int, float] = {}
        for frame in self.wire.sent:
            obj = self.plant.handle(frame, t1)
            self.autopilot.handle(frame, t1)
            if isinstance(obj, self._status) and obj.transfer_id == want:
                got[obj.actuator_id] = obj.position
        return got.get(self.plant.actuator_id), got.get(self.plant.rudder_actuator_id)
