"""``auv-pil``: processor in the loop. The C core flies as firmware on an emulated Cortex-M4F
(QEMU ``-M mps2-an386``), in place of ``auv-autopilot``, against ``auv-plant``:

    auv-sil --autopilot pil --initial=-4,15,0 --duration 60 --out DIR

This process is the bridge between the plant's MAVLink/UDP datagrams and the firmware's UART
byte stream (QEMU's ``-serial stdio``: QEMU's stdin and stdout are the UART's RX and TX). It
binds the plant port as ``auv-autopilot`` does (``--plant-port``, 0: a free one, written to
``--ready-file``), writes every datagram of the bound plant (its first sender) unchanged into
the UART, and sends each MAVLink frame the firmware writes back to the plant as one datagram.
It does not decide anything: the firmware validates, counts and answers
(``firmware_c/targets/mps2-an386/README.md`` has the UART protocol). From the firmware's own
reports it writes what ``auv-autopilot`` writes, so that ``auv-sil`` merges and summarises both
the same way:

* ``log.csv``: one row per control step, from the step's ``AUV_ROW`` report (a
  DEBUG_FLOAT_ARRAY: the command sent, the status and every term of the law, float32 as the
  firmware computed them) and the measured state of the sample it answers (decoded here with
  the runtime's own :func:`autopilot.runtime.mavlink_codec.sample_from_odometry`, the same
  float32 fields the firmware decoded); the columns of :func:`autopilot.cycle.cycle`'s row, the
  same rules (no row for an invalid sample; NaN terms before the first valid step);
* ``summary.json``: the firmware's counters (NAMED_VALUE_INT: samples stepped, refused by
  kind, watchdog trips, stack high-water mark, the largest step in SysTick ticks), its
  events (STATUSTEXT), the watchdog's trips with the wall time from the last sample forwarded
  to the first neutral command, and the bridge's own counters;
* ``uart.tlog``: every frame both ways (the plant's and the firmware's; not bytes that do not
  parse), stamped as the runtime's lockstep tlogs are (the run's epoch + the sample time). The
  firmware's heartbeats and counters carry its own clock (SysTick on host time), so only the
  frames that answer samples repeat byte for byte from run to run.

Only what the firmware has is flown: the core's law with the parameter table's defaults
(the generated header), lockstep, no failsafe supervisor (its watchdog only), no ground
station, no CAN servo, no bottom following. ``auv-sil`` refuses the rest with one line
(:func:`check_pil_args`). Exit status: 0 the run ended (the plant's end-of-run heartbeat; the
firmware exits QEMU with 0), 1 the firmware or QEMU failed, 2 bad input, 3 the plant fell
silent for ``--timeout`` seconds after its first datagram.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path as FsPath

from autopilot.params import SHARED, ParamError, Params
from autopilot.record import LogRow
from autopilot.runtime.mavlink3d import sample3_from_odometry
from autopilot.runtime.mavlink_codec import (
    AUTOPILOT_COMPID,
    AUTOPILOT_SYSID,
    PLANT_COMPID,
    PLANT_SYSID,
    mavlink,
    sample_from_odometry,
)
from autopilot.runtime.recorder import Recorder, check_output_dir
from autopilot.runtime.tlog import Tlog, resolve_epoch

from ..scenario import Scenario, ScenarioError

__all__ = ["main", "FIRMWARE_DIR", "IMAGE", "qemu_argv", "build_image", "PilError", "Bridge",
           "row_from_report", "check_pil_params", "ROW_FIELDS", "COUNTERS"]

log = logging.getLogger("auv-pil")

FIRMWARE_DIR = FsPath(__file__).resolve().parents[2] / "firmware_c"
#: the firmware image (``make -C firmware_c pil``)
IMAGE = FIRMWARE_DIR / "build" / "pil" / "auv_pil.elf"
#: the 3-D image (``-DAUV_PIL_3D``, the same make target): a ``model = "6dof"`` scenario
IMAGE3 = FIRMWARE_DIR / "build" / "pil" / "auv_pil3.elf"
#: s of wall time the 3-D image has to answer the path message
PATH_TIMEOUT_S = 5.0
#: the path message (the 3-D image's README): DEBUG_FLOAT_ARRAY "AUV_PATH", array_id 2
PATH_ARRAY_ID = 2
PATH_KIND_LAWNMOWER = 1.0
QEMU = "qemu-system-arm"
#: s of wall time the firmware has to send its boot heartbeat
BOOT_TIMEOUT_S = 10.0
#: s of wall time the firmware has to exit after the plant's end-of-run heartbeat
EXIT_TIMEOUT_S = 5.0

#: data[] of the AUV_ROW report (DEBUG_FLOAT_ARRAY array_id 1): value name -> index, and the
#: firmware's counters (NAMED_VALUE_INT) in report order: both from autopilot/data/shared.toml,
#: the table the firmware's generated header (auv_shared_gen.h) has too
ROW_FIELDS: tuple[str, ...] = tuple(sorted(SHARED.pil_row, key=SHARED.pil_row.__getitem__))
_RI = SHARED.pil_row
ROW_ARRAY_ID = 1
ROW_NAME = "AUV_ROW"
COUNTERS: tuple[str, ...] = tuple(sorted(SHARED.pil_counter, key=SHARED.pil_counter.__getitem__))
#: the firmware's refusal counters as the runtime's bad-input kinds (link.plant.bad)
_BAD_KINDS = {"RX_STALE": "time", "RX_INVALID": "invalid", "RX_FOREIGN": "foreign",
              "RX_UNEXP": "unexpected", "RX_BADCRC": "bad_crc", "RX_UNSUPP": "unsupported",
              "RX_GARBAGE": "garbage"}
#: SysTick of the board (QEMU mps2-an386: 25 MHz processor clock)
SYSTICK_HZ = 25e6

_NAN = math.nan


class PilError(RuntimeError):
    """The firmware or QEMU failed (cannot build, start, boot, or it died)."""


def qemu_argv(image: str | os.PathLike = IMAGE, icount_shift: int | None = None,
              qemu: str = QEMU) -> list[str]:
    """QEMU's command line for the firmware: the UART on stdin/stdout (binary), no display, no
    monitor, no network, semihosting for the firmware's exit code; with ``icount_shift`` a
    deterministic instruction counter (1 instruction = 2**shift ns of virtual time; ``sleep=off``:
    an idle WFI jumps to the next timer at once, so the counts repeat exactly; the firmware's
    watchdog then runs on virtual time, tools/bench_pil.py)."""
    argv = [qemu, "-M", "mps2-an386", "-cpu", "cortex-m4", "-kernel", str(image),
            "-display", "none", "-monitor", "none", "-serial", "stdio", "-nodefaults",
            "-nic", "none", "-semihosting-config", "enable=on,target=native"]
    if icount_shift is not None:
        argv += ["-icount", f"shift={int(icount_shift)},sleep=off"]
    return argv


def build_image(three_d: bool = False, make: str = "make") -> FsPath:
    """``make -C firmware_c pil`` (make rebuilds what is stale) and the image's path. Raises
    PilError with the build's last lines when it fails or leaves no image (a missing cross
    compiler: ``firmware_c/setup.sh`` installs it)."""
    if shutil.which(make) is None:
        raise PilError(f"{make} not found (firmware_c/setup.sh installs the C tools)")
    r = subprocess.run([make, "-s", "-C", str(FIRMWARE_DIR), "pil"], capture_output=True,
                       text=True)
    img = IMAGE3 if three_d else IMAGE
    if r.returncode != 0 or not img.exists() or "SKIP" in r.stdout:
        tail = " | ".join((r.stdout + r.stderr).strip().splitlines()[-3:])
        raise PilError(f"cannot build the firmware (make -C firmware_c pil): {tail}")
    return img


def path_numbers(scen: Scenario) -> tuple[float, ...]:
    """The 3-D image's path message data (kind 1, LEGS, LENGTH_M, SPACING_M, RADIUS_M, the depth
    [m]) of a ``model = "6dof"`` scenario. The message carries float32: the firmware builds the
    lawnmower from them in double as autopilot/path3d.py does, so a number that float32 does
    not hold exactly is refused (ValueError, one line), as is a helix (not in the firmware)."""
    from autopilot.path3d import Lawnmower

    from ..run_spec import spec3_from_scenario

    path = spec3_from_scenario(scen).path
    if not isinstance(path, Lawnmower):
        raise ValueError(f"the 3-D firmware flies lawnmower paths only, not {scen.path!r}")
    vals = (PATH_KIND_LAWNMOWER, float(path.legs), path.leg_m, path.spacing_m, path.radius_m,
            path.depth_m)
    for name, v in zip(("LEGS", "LENGTH_M", "SPACING_M", "RADIUS_M", "depth"), vals[1:],
                       strict=True):
        if _f32(v) != v:
            raise ValueError(f"the 3-D firmware takes the path's numbers as float32: {name} = "
                             f"{v!r} is not one (e.g. {_f32(v)!r})")
    return vals


def _f32(v: float) -> float:
    import struct

    return struct.unpack("<f", struct.pack("<f", v))[0]


def check_pil_params(scen: Scenario) -> None:
    """The firmware flies the parameter table's defaults (its generated header): a scenario
    that changes a parameter, turns bottom following on or puts a CAN servo in the loop is
    refused. Raises ValueError with one line."""
    if scen.servo:
        raise ValueError("the firmware has no CAN servo link: drop --servo")
    if scen.model == "6dof":
        path_numbers(scen)
    p = Params(scen.core_params()).as_dict()
    d = Params({}).as_dict()
    diff = [f"{k}={p[k]:g} (firmware {d[k]:g})" for k in d if p[k] != d[k]]
    if diff:
        raise ValueError("the firmware flies the parameter table's defaults (generated "
                         "header), this scenario changes " + ", ".join(diff))


def row_from_report(tu: int, h: float, sample, fin_meas: float, data: Sequence[float]) -> LogRow:
    """The log row of one control step: the measured state of the sample answered (``sample``:
    :class:`autopilot.runtime.mavlink_codec.Sample`, ``tu`` its time [us]), the fin angle
    reported with it [rad], and the firmware's AUV_ROW ``data``. The control time is the
    lockstep runtime's, t = k h with k = round(time_usec / (h 1e6)). The columns and their
    rules are those of :func:`autopilot.cycle.cycle` (no supervisor, no bottom following)."""
    t = int(round(tu / (h * 1e6))) * h
    r = _RI
    cmd, status, s = data[r["DELTA_C"]], data[r["STATUS"]], data[r["S"]]
    head = (t, sample.x, sample.z, sample.theta, sample.w, sample.q, fin_meas, cmd)
    if data[r["HAS_DIAG"]] != 1.0:  # no valid step yet: the cycle's row without a diag
        vals = (*head, _NAN, _NAN, _NAN, _NAN, s, *(_NAN,) * 15, status, _NAN, _NAN, _NAN,
                _NAN, _NAN, _NAN, _NAN)
    else:
        law = tuple(data[r[n]] for n in (
            "V_V", "Q_D", "S_DOT", "A", "DELTA_0", "DELTA_1A", "E_SGN", "COMP", "DELTA_CA",
            "SATURATED", "E_HAT", "W0_NORM", "W1_NORM", "W2_NORM"))
        vals = (*head, data[r["X_E"]], data[r["Z_E"]], data[r["V_E"]], data[r["Q_E"]], s,
                sample.u, *law, status, data[r["X_D"]], data[r["Z_D"]], data[r["V_D"]],
                _NAN, _NAN, _NAN, _NAN)
    return LogRow._make(vals)


def row3_from_report(tu: int, h: float, smp, fin: tuple[float, float], data: Sequence[float],
                     path) -> tuple:
    """The 3-D cycle's row (:func:`autopilot.cycle3.cycle3`'s: the 2-D cycle's columns with x
    the north position, then :data:`autopilot.record3.LATERAL_COLUMNS`) of one control step of
    the 3-D image: ``smp`` the :class:`autopilot.runtime.mavlink3d.Sample3` answered, ``fin``
    the (elevator, rudder) angles reported with it [rad], ``data`` the AUV_ROW, ``path`` the
    run's horizontal curve (the segment label at s_h, as cycle3 reads it)."""
    from autopilot.record import N_CYCLE_COLUMNS

    r = _RI
    r2 = row_from_report(tu, h, smp, fin[0], data)[:N_CYCLE_COLUMNS]
    s_h = data[r["S_H"]]
    if data[r["H_HAS_DIAG"]] == 1.0:
        seg = path.segments[path.locate(s_h)].label
        lat = (data[r["H_Z_E"]], -data[r["H_V_E"]], -data[r["H_Q_D"]], -data[r["H_Q_E"]], s_h,
               data[r["H_X_D"]], data[r["H_Z_D"]], float(seg), data[r["H_SATURATED"]],
               data[r["H_STATUS"]], -data[r["H_DELTA_CA"]], data[r["H_E_HAT"]],
               data[r["H_W1_NORM"]])
    else:
        lat = (_NAN,) * 13
    psi_u = data[r["PSI_U"]]
    return (*r2, smp.y, smp.phi, psi_u if psi_u == psi_u else smp.psi, smp.v, smp.p, smp.r,
            fin[1], data[r["RUDDER_C"]], data[r["XI"]], *lat)


class Bridge:
    """The UART <-> UDP bridge and the firmware's recorder (see the module doc). ``proc``: the
    QEMU process (stdin/stdout pipes); ``sock``: the bound plant socket."""

    def __init__(self, proc: subprocess.Popen, sock: socket.socket, h: float, out: FsPath,
                 timeout_s: float, progress_file: str | None, tlog_epoch_s: int,
                 path3=None) -> None:
        self.proc = proc
        #: the 3-D run's horizontal curve (None: a 2-D run)
        self.path3 = path3
        self.path_answer: int | None = None
        self.sock = sock
        self.h = h
        self.timeout_s = timeout_s
        self.progress_file = progress_file
        self.rec = Recorder(out, three_d=path3 is not None)
        self.tlog = Tlog(out / "uart.tlog")
        self.epoch_us = int(tlog_epoch_s) * 1_000_000
        self.fw = mavlink.MAVLink(None, AUTOPILOT_SYSID, AUTOPILOT_COMPID)
        self.fw.robust_parsing = True
        self.pl = mavlink.MAVLink(None, PLANT_SYSID, PLANT_COMPID)
        self.pl.robust_parsing = True
        self.plant_addr: tuple | None = None
        self.pending: dict[int, tuple] = {}  # time_usec -> (sample, fin angle) forwarded
        self.counters: dict[str, int] = {}
        self.stats = {"datagrams_in": 0, "datagrams_foreign_addr": 0, "bytes_to_uart": 0,
                      "bytes_from_uart": 0, "frames_from_firmware": 0, "commands": 0,
                      "neutral_commands": 0, "rows": 0, "rows_without_sample": 0,
                      "firmware_bad_frames": 0, "plant_samples_invalid_here": 0}
        self.watchdog: list[dict] = []
        self.t_us = -1  # the newest sample time forwarded [us] (-1: none yet)
        self.last_dgram_wall: float | None = None
        self.last_sample_wall: float | None = None
        self.wall0 = time.monotonic()
        self.end_reason = ""
        self.ended = False
        self._progress_next = 0.0
        self.fw_heartbeat = False
        self.fw_status = None
        self.step_ticks_sum = 0.0
        self._usel: selectors.BaseSelector | None = None

    # --- firmware side ---------------------------------------------------------------------
    def wait_boot(self, timeout_s: float = BOOT_TIMEOUT_S) -> None:
        """Read the UART until the firmware's first HEARTBEAT. Raises PilError."""
        deadline = time.monotonic() + timeout_s
        fd = self.proc.stdout.fileno()
        while not self.fw_heartbeat:
            left = deadline - time.monotonic()
            if left <= 0:
                raise PilError(f"the firmware sent no heartbeat within {timeout_s:g} s of boot")
            if self._uart_readable(min(left, 0.2)) and not self._from_uart(fd):
                raise PilError("QEMU exited during boot: " + self.describe_exit())

    def send_path(self, numbers: Sequence[float], timeout_s: float = PATH_TIMEOUT_S) -> int:
        """The 3-D image's path message, and its answer (the number of segments). Raises
        PilError when the firmware refuses it or does not answer (not the 3-D image)."""
        msg = mavlink.MAVLink_debug_float_array_message(
            0, b"AUV_PATH", PATH_ARRAY_ID, list(numbers) + [0.0] * (58 - len(numbers)))
        raw = msg.pack(self.pl)
        self.tlog.write(self.epoch_us, raw)
        self._to_uart(raw)
        deadline = time.monotonic() + timeout_s
        fd = self.proc.stdout.fileno()
        while self.path_answer is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise PilError(f"the firmware did not answer the 3-D path within {timeout_s:g} s "
                               f"(is {IMAGE3.name} the image?)")
            if self._uart_readable(min(left, 0.2)) and not self._from_uart(fd):
                raise PilError("QEMU exited on the path message: " + self.describe_exit())
        if self.path_answer < 1:
            raise PilError(f"the firmware refused the 3-D path {list(numbers)}")
        return self.path_answer

    def _from_uart(self, fd: int) -> bool:
        """Read what the UART sent; False at end of file (QEMU exited)."""
        data = os.read(fd, 65536)
        if not data:
            return False
        self.stats["bytes_from_uart"] += len(data)
        msgs = self.fw.parse_buffer(data) or []
        for m in msgs:
            self._firmware_msg(m)
        return True

    def _firmware_msg(self, m) -> None:
        mid = m.get_msgId()
        if mid < 0:  # pymavlink's MAVLink_bad_data: a corrupted frame from the UART
            self.stats["firmware_bad_frames"] += 1
            return
        st = self.stats
        st["frames_from_firmware"] += 1
        raw = bytes(m.get_msgbuf())
        self.tlog.write(self.epoch_us + max(self.t_us, 0), raw)
        if mid == mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
            st["commands"] += 1
            if not (m.flags & mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP):
                st["neutral_commands"] += 1
                self._neutral(m)
            if self.plant_addr is not None:
                self._send_plant(raw)
        elif mid == mavlink.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY:
            if m.array_id == ROW_ARRAY_ID:
                self._row(m)
        elif mid == mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT:
            if m.name == "PATH_SEGS":
                self.path_answer = int(m.value)
            else:
                self.counters[m.name] = int(m.value)
        elif mid == mavlink.MAVLINK_MSG_ID_STATUSTEXT:
            self._event(m.text)
        elif mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            self.fw_heartbeat = True
            self.fw_status = int(m.system_status)

    def _t(self) -> float:
        """The control time [s] of the newest sample forwarded (0 before the first)."""
        return int(round(max(self.t_us, 0) / (self.h * 1e6))) * self.h

    def _event(self, text: str) -> None:
        """A firmware STATUSTEXT as an event; the watchdog's under the runtime's names of the
        sensor-loss failsafe (so that ``auv-sil``'s failsafe line reports them)."""
        low = text.lower()
        if low.startswith("watchdog:") and "neutral" in low:
            text = f"sensor failsafe (firmware {text})"
        elif low.startswith("watchdog") and "clear" in low:
            text = f"sensor data back (firmware {text})"
        self.rec.event(self._t(), mavlink.MAV_SEVERITY_INFO, text)

    def _neutral(self, m) -> None:
        """A watchdog command (not lockstep): its value and the wall time since the last new
        valid sample was forwarded; one entry per trip (a trip ends with the next step the
        firmware reports)."""
        now = time.monotonic()
        if self.watchdog and self.watchdog[-1]["open"]:
            self.watchdog[-1]["commands"] += 1
            return
        since = now - self.last_sample_wall if self.last_sample_wall is not None else None
        self.watchdog.append({"open": True, "t_s": self._t(), "value_rad": float(m.controls[0]),
                              "wall_s_after_last_sample": since, "commands": 1})

    def _row(self, m) -> None:
        tu = int(m.time_usec)
        got = self.pending.pop(tu, None)
        if got is None:  # a row for a sample not forwarded (never expected)
            self.stats["rows_without_sample"] += 1
            return
        # samples older than the answered one will not get a row (invalid ones): forget them
        for k in [k for k in self.pending if k < tu]:
            del self.pending[k]
        sample, fin = got
        if self.watchdog and self.watchdog[-1]["open"]:  # stepping again: the trip is over
            self.watchdog[-1]["open"] = False
        data = list(m.data)
        if self.path3 is not None:
            self.rec.row(row3_from_report(tu, self.h, sample, fin, data, self.path3))
        else:
            self.rec.row(row_from_report(tu, self.h, sample, fin, data))
        self.stats["rows"] += 1
        self.step_ticks_sum += data[_RI["STEP_TICKS"]]

    # --- plant side ------------------------------------------------------------------------
    def _send_plant(self, raw: bytes) -> None:
        try:
            self.sock.sendto(raw, self.plant_addr)
        except OSError as exc:
            log.warning("cannot send to the plant %s: %s", self.plant_addr, exc)

    def _from_plant(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            if self.plant_addr is None:
                self.plant_addr = addr
            elif addr != self.plant_addr:  # the bridge forwards the bound plant only
                self.stats["datagrams_foreign_addr"] += 1
                continue
            self.stats["datagrams_in"] += 1
            self.last_dgram_wall = time.monotonic()
            self._note(data)
            self._to_uart(data)

    def _note(self, data: bytes) -> None:
        """What the log needs of a datagram (its sample and fin angle) and the end of the
        run; the firmware does the validation, this only mirrors it for the row."""
        fin = _NAN
        for m in self.pl.parse_buffer(data) or []:
            mid = m.get_msgId()
            if mid >= 0:  # one tlog record per frame (the runtime's tlogs); garbage: none
                self.tlog.write(self.epoch_us + max(self.t_us, 0), bytes(m.get_msgbuf()))
            if mid == mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
                fin = ((float(m.actuator[0]), float(m.actuator[1])) if self.path3 is not None
                       else float(m.actuator[0]))
            elif mid == mavlink.MAVLINK_MSG_ID_ODOMETRY:
                if self.path3 is not None:
                    smp, _why = sample3_from_odometry(m)
                    if not isinstance(fin, tuple):  # no fin status before it: NaN angles
                        fin = (_NAN, _NAN)
                else:
                    smp, _why = sample_from_odometry(m)
                tu = int(m.time_usec)
                if smp is None:
                    self.stats["plant_samples_invalid_here"] += 1
                elif tu > self.t_us:  # a new valid sample: what feeds the firmware's watchdog
                    self.pending[tu] = (smp, fin)
                    self.last_sample_wall = self.last_dgram_wall
                if tu > self.t_us:
                    self.t_us = tu
            elif (mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT
                  and m.system_status == mavlink.MAV_STATE_POWEROFF):
                self.ended = True
                self.end_reason = "plant: end of scenario"

    def _to_uart(self, data: bytes) -> None:
        fd = self.proc.stdin.fileno()
        view = memoryview(data)
        while view:
            try:
                n = os.write(fd, view)
            except BlockingIOError:
                self._pump_uart(0.01)  # the pipe is full: let the firmware read
                continue
            view = view[n:]
        self.stats["bytes_to_uart"] += len(data)

    def _uart_readable(self, wait_s: float) -> bool:
        """Whether the UART has bytes within ``wait_s`` seconds (the bridge's one UART
        selector, made once)."""
        if self._usel is None:
            self._usel = selectors.DefaultSelector()
            self._usel.register(self.proc.stdout.fileno(), selectors.EVENT_READ)
        return bool(self._usel.select(wait_s))

    def _pump_uart(self, wait_s: float) -> None:
        if self._uart_readable(wait_s):
            self._from_uart(self.proc.stdout.fileno())

    # --- the run ---------------------------------------------------------------------------
    def run(self) -> int:
        """Bridge until the plant's end-of-run heartbeat and the firmware's exit (0), QEMU's
        death (1) or the plant's silence (3)."""
        sel = selectors.DefaultSelector()
        ufd = self.proc.stdout.fileno()
        sel.register(ufd, selectors.EVENT_READ, "uart")
        sel.register(self.sock, selectors.EVENT_READ, "udp")
        os.set_blocking(self.proc.stdin.fileno(), False)
        exit_deadline = None
        try:
            while True:
                for key, _ in sel.select(0.05):
                    if key.data == "udp":
                        self._from_plant()
                    elif not self._from_uart(ufd):
                        sel.unregister(ufd)
                        return self._qemu_ended()
                now = time.monotonic()
                if self.ended and exit_deadline is None:
                    exit_deadline = now + EXIT_TIMEOUT_S
                if exit_deadline is not None and now > exit_deadline:
                    self.end_reason = (f"the firmware did not exit {EXIT_TIMEOUT_S:g} s after "
                                       "the plant's end-of-run heartbeat")
                    return 1
                if (not self.ended and self.last_dgram_wall is not None
                        and now - self.last_dgram_wall > self.timeout_s):
                    self.end_reason = (f"no datagram from the plant for {self.timeout_s:g} s "
                                       f"(t = {self._t():.3f} s)")
                    return 3
                self.rec.maybe_flush()
                self._progress(now)
        finally:
            sel.close()

    def _qemu_ended(self) -> int:
        rc = self.proc.wait()
        if self.ended and rc == 0:
            self.end_reason = self.end_reason or "done"
            return 0
        self.end_reason = "QEMU exited before the end of the run: " + self.describe_exit()
        return 1

    def describe_exit(self) -> str:
        rc = self.proc.poll()
        if rc is None:
            return "running"
        if rc < 0:
            return f"killed by {signal.Signals(-rc).name}"
        return f"exit status {rc}"

    def _progress(self, now: float) -> None:
        if not self.progress_file or now < self._progress_next:
            return
        self._progress_next = now + 0.5
        tmp = self.progress_file + ".tmp"
        with open(tmp, "w") as f:
            json.dump({"t": max(self.t_us, 0) * 1e-6, "steps": self.stats["rows"],
                       "wall": now - self.wall0}, f)
        os.replace(tmp, self.progress_file)

    def summary(self, status: int) -> dict:
        """The autopilot-side summary (the keys ``auv-sil`` reads) with the firmware's own."""
        c = self.counters
        bad = {kind: int(c.get(name, 0)) for name, kind in _BAD_KINDS.items()}
        bad["foreign_address"] = self.stats["datagrams_foreign_addr"]
        rows = self.stats["rows"]
        trips = [{k: v for k, v in w.items() if k != "open"} for w in self.watchdog]
        tick_us = 1e6 / SYSTICK_HZ
        return {
            "autopilot": "pil",
            "firmware": {
                "image": str(IMAGE3 if self.path3 is not None else IMAGE), "counters": dict(c), "watchdog_trips": trips,
                "status_at_end": self.fw_status,
                "stack_max_bytes": c.get("STACK_MAX"),
                "step_ticks_mean": self.step_ticks_sum / rows if rows else None,
                "step_ticks_max": c.get("STEP_TICKS"),
                "systick_hz": SYSTICK_HZ,
            },
            "bridge": dict(self.stats),
            "link": {"plant": {"bad": bad, "bad_total": sum(bad.values()),
                               "repeats": int(c.get("RX_REPEAT", 0))}},
            "runtime": {"exit_reason": self.end_reason or "?", "exit_status": status,
                        "failsafe_events": len(self.watchdog), "armed_at_end": True},
            "failsafe": {"events": []},
            "timing_us_per_step": (
                {"firmware auv_step (SysTick)": self.step_ticks_sum / rows * tick_us}
                if rows else {}),
        }


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auv-pil", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", required=True, metavar="FILE", help="the run's scenario file")
    p.add_argument("--clock", choices=("lockstep",), default="lockstep")
    p.add_argument("--plant-port", type=int, default=0, help="UDP port for the plant (0: free)")
    p.add_argument("--timeout", type=float, default=5.0,
                   help="s without a datagram from the plant (after its first) before exit 3")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--ready-file", default=None, help="write the bound port here (JSON)")
    p.add_argument("--progress-file", default=None)
    p.add_argument("--tlog-epoch", default=None, metavar="SECONDS|now")
    p.add_argument("--image", default=None, help="firmware ELF (default: make -C firmware_c pil)")
    p.add_argument("--qemu", default=QEMU, help="qemu-system-arm executable")
    return p


class _Stop(Exception):
    pass


def _on_signal(signum, _frame):
    raise _Stop(signal.Signals(signum).name)


def main(argv: Sequence[str] | None = None) -> int:
    """auv-pil (see the module doc for the exit status)."""
    logging.basicConfig(level=logging.INFO, format="auv-pil: %(message)s")
    a = build_parser().parse_args(argv)
    try:
        if not (math.isfinite(a.timeout) and a.timeout > 0):
            raise ValueError("--timeout must be positive [s]")
        if not 0 <= a.plant_port <= 65535:
            raise ValueError(f"--plant-port {a.plant_port} out of range [0, 65535]")
        scen = Scenario.load(a.scenario)
        check_pil_params(scen)
        three_d = scen.model == "6dof"
        numbers = path_numbers(scen) if three_d else None
        h = 1.0 / scen.rate_hz()
        out = check_output_dir(a.out, "--out")
        epoch = resolve_epoch(a.tlog_epoch)
        if shutil.which(a.qemu) is None and not FsPath(a.qemu).exists():
            raise ValueError(f"{a.qemu} not found (firmware_c/setup.sh installs qemu-system-arm)")
    except (ValueError, ScenarioError, ParamError, OSError) as exc:
        print(f"auv-pil: error: {exc}", file=sys.stderr)
        return 2
    try:
        image = FsPath(a.image) if a.image else build_image(three_d)
        if not image.is_file():
            raise PilError(f"--image {image}: no such file")
    except PilError as exc:
        print(f"auv-pil: error: {exc}", file=sys.stderr)
        return 1
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", a.plant_port))
    except OSError as exc:
        print(f"auv-pil: error: cannot bind UDP 127.0.0.1:{a.plant_port}: {exc.strerror}",
              file=sys.stderr)
        return 2
    sock.setblocking(False)
    qlog = open(out / "qemu.log", "wb")
    proc = subprocess.Popen(qemu_argv(image, qemu=a.qemu), stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=qlog)  # in this process group
    path3 = None
    if three_d:
        from ..run_spec import spec3_from_scenario

        path3 = spec3_from_scenario(scen).path.horizontal()
    br = Bridge(proc, sock, h, out, a.timeout, a.progress_file, epoch, path3)
    status = 1
    signal.signal(signal.SIGTERM, _on_signal)
    try:
        br.wait_boot()
        if numbers is not None:
            br.send_path(numbers)
        if a.ready_file:
            tmp = a.ready_file + ".tmp"
            with open(tmp, "w") as f:
                json.dump({"plant_port": sock.getsockname()[1], "gcs_port": None,
                           "qemu_pid": proc.pid, "image": str(image)}, f)
            os.replace(tmp, a.ready_file)
        status = br.run()
    except PilError as exc:
        br.end_reason = str(exc)
        status = 1
    except (KeyboardInterrupt, _Stop) as exc:
        br.end_reason = f"stopped by {exc or 'SIGINT'}"
        status = 1
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        qlog.close()
        try:
            br.rec.write(br.summary(status))
        finally:
            br.tlog.close()
            sock.close()
    if status != 0:
        print(f"auv-pil: error: {br.end_reason}", file=sys.stderr)
    return status


if __name__ == "__main__":
    sys.exit(main())
