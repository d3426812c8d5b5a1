"""How a CAN node of this project logs a frame (both profiles, the autopilot's links and the
simulated servo; docs/dronecan.md "CAN logs").

* Time stamps, one clock per log: in lockstep ``epoch + simulated time`` [s], the epoch the
  tlogs use (:func:`autopilot.runtime.tlog.resolve_epoch`: ``--tlog-epoch``, else
  ``SOURCE_DATE_EPOCH``, else the start time), so a log shows the day of the run and two runs
  with one epoch give byte-identical logs; in real time the wall clock (``time.time()``): a
  sent frame when it is sent, a received frame its interface's reception stamp (python-can's
  stamps are seconds since the epoch), or the wall clock when it has none.
* Direction: python-can's ``is_rx`` (candump's ``T``/``R`` suffix), set by who logs, never
  taken from the frame object: SocketCAN marks every frame from another process of the same
  host as not received (``MSG_DONTROUTE``), and in process the frame objects are shared by the
  nodes.

The frame is logged as a copy: the object the bus or another node holds is not changed.
"""

from __future__ import annotations

import time
from typing import Any

import can

__all__ = ["log_frame", "rx_time", "stamp_of"]


def stamp_of(lockstep: bool, now: float, epoch_s: float | None,
             received: can.Message | None = None) -> float:
    """The log time stamp [s since 1970] of a frame handled at ``now`` (the node's clock:
    simulated time in lockstep): lockstep ``epoch_s + now`` (``epoch_s`` None: 0); real time
    the interface's stamp of a ``received`` frame if it has one, else ``time.time()``."""
    if lockstep:
        return (epoch_s or 0.0) + now
    if received is not None and received.timestamp:
        return float(received.timestamp)
    return time.time()


def rx_time(lockstep: bool, now: float, received: can.Message) -> float:
    """The time [s] a frame came off the bus, to judge how far apart two frames of a stream
    were: lockstep ``now`` (the step's clock); real time the interface's receive stamp when it
    has one (SocketCAN, udp_multicast: the kernel's), else ``now``. A node that could not read
    for a while (start-up, a CPU stall) then reads frames queued long apart in one burst, and
    frames the full queue dropped leave a gap in the sequence: on its own clock the gap would
    look like a second sender's frames arriving together (issue 22's CI run)."""
    if not lockstep and received.timestamp:
        return float(received.timestamp)
    return now


def log_frame(log: Any, msg: can.Message, *, rx: bool, stamp: float) -> None:
    """Give ``log`` (a python-can Listener, or None: nothing) a copy of ``msg`` stamped
    ``stamp`` [s] with direction ``rx`` (True received, False sent)."""
    if log is None:
        return
    log(can.Message(timestamp=stamp, arbitration_id=msg.arbitration_id,
                    is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                    is_error_frame=msg.is_error_frame, channel=msg.channel, dlc=msg.dlc,
                    data=bytes(msg.data), is_fd=msg.is_fd, is_rx=rx,
                    bitrate_switch=msg.bitrate_switch,
                    error_state_indicator=msg.error_state_indicator, check=False))
