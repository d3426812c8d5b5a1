"""The CAN servo path in one process: the frames the autopilot, the servo and the plant
exchange over CAN in lockstep, encoded and decoded by the same codec, without a bus.

``auv-sim run --servo`` uses it so the in-process simulator applies the same quantisation
(0.01 deg) and the same servo model (``sim_plant.servo_node.ServoModel``) as the chain
plant -> MAVLink -> autopilot -> CAN -> servo -> CAN -> plant, step for step.
"""

from __future__ import annotations

import math

import can

from autopilot.runtime import servo_codec as sc
from autopilot.runtime.servo_link import ServoLink

from .servo_node import Fault, ServoConfig, ServoModel, status_of

__all__ = ["ServoChain"]


class ServoChain:
    """Autopilot's ServoLink -> FIN_CMD -> servo model -> FIN_STATUS -> plant's ServoLink."""

    def __init__(self, cfg: ServoConfig, period_s: float, faults: tuple[Fault, ...] = ()) -> None:
        self.h = period_s
        self.autopilot = ServoLink(None, lockstep=True)  # encodes, no bus
        self.servo_rx = sc.Decoder(accept=(sc.CMD_ID,))
        self.model = ServoModel(cfg, faults)
        self.plant = ServoLink(None, lockstep=True)  # decodes what the servo sends
        self.counter = 0

    def step(self, k: int, delta_c_rad: float) -> float | None:
        """The command of step k goes out; the fin angle at t_{k+1} [rad] as the plant reads it
        (None if the servo's status was refused or suppressed, as a silent servo's is)."""
        self.autopilot.send_command(delta_c_rad, k * self.h, step=k)
        cmd = self.servo_rx.decode(self.autopilot.last_frame)
        if cmd is None:  # pragma: no cover - our own frames are valid
            raise RuntimeError(f"servo refused a command: {self.servo_rx.last_reason}")
        self.model.command(cmd.step * self.h, cmd.angle_deg, cmd.enable)
        self.model.advance((cmd.step + 1) * self.h)
        st = status_of(self.model, self.counter, cmd.step + 1)
        if self.model.fault("silent") is not None:
            return None
        self.counter = (self.counter + 1) & 0x0F
        frame = can.Message(arbitration_id=sc.STATUS_ID, data=sc.encode_status(st),
                            is_extended_id=False)
        got = self.plant.handle(frame, (k + 1) * self.h)
        self.autopilot.handle(frame, (k + 1) * self.h)  # the autopilot reads the bus too
        return None if not isinstance(got, sc.Status) else math.radians(got.meas_deg)
