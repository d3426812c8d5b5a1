#!/usr/bin/env python3
"""The autopilot firmware on the emulated Cortex-M4F (QEMU mps2-an386): instructions per control
step, CPU share, flash, RAM and stack (firmware_c/targets/mps2-an386/README.md).

    python tools/bench_pil.py             # build (make pil), fly Case I, print the figures
    python tools/bench_pil.py --static    # image figures only (no QEMU): make pil-report
    python tools/bench_pil.py --repeat 2  # fly twice and check the instruction figures agree

The flight: Case I (saturated controller, x, z, theta = -4 m, 15 m, 0) in lockstep, the plant
(sim_plant.models.plant.Plant, Table I, disturbance (39)) integrated here in Python with the
firmware's command, each sample sent as the plant sends it (ACTUATOR_OUTPUT_STATUS, then
ODOMETRY) through the UART. QEMU runs the bench image (auv_pil_bench.elf: each step starts right
after a SysTick interrupt) with ``-icount shift=0,sleep=off``: one instruction is 1 ns of virtual
time and SysTick counts the 25 MHz processor clock, so one tick of the AUV_ROW step count is 40
instructions, and a step that starts at the same phase of the tick always gives the same count
(``sleep=off``: the idle WFI jumps to the interrupt exactly); the figures are repeatable.

Also the driver of the firmware over its UART (:class:`PilQemu`), used by
tests/c/test_pil_firmware.py.
"""

from __future__ import annotations

import argparse
import math
import os
import queue
import re
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

FW = ROOT / "firmware_c"
from sim_plant.processes.pil import IMAGE as ELF  # noqa: E402  (the flight image, the bridge's)
from sim_plant.processes.pil import build_image, qemu_argv  # noqa: E402

PIL_BUILD = ELF.parent
BENCH_ELF = PIL_BUILD / "auv_pil_bench.elf"
#: the 3-D images (-DAUV_PIL_3D: auv_step3 on the 6-DOF ODOMETRY; make pil)
ELF3 = PIL_BUILD / "auv_pil3.elf"
BENCH3_ELF = PIL_BUILD / "auv_pil3_bench.elf"
#: the 3-D flight of the figures: the issue-24 SIL's lawnmower
PATH3 = "lawnmower:2,40,25,10"
PIL_OBJECTS = ("startup", "board", "main")

#: SysTick's clock on mps2-an386 in QEMU (SYSCLK_FRQ) [Hz]
SYSCLK_HZ = 25_000_000
#: instructions per SysTick count under -icount shift=0 (1 ns per instruction, 40 ns per count)
INSN_PER_TICK = 1_000_000_000 // SYSCLK_HZ
#: the goals
FLASH_GOAL = 64 * 1024
RAM_GOAL = 16 * 1024
CPU_GOAL = 0.05
#: the target part for the CPU share: a 168 MHz Cortex-M4F (STM32F4 class) at the 200 Hz rate
TARGET_HZ = 168e6
#: cycles per instruction: 1.0 best case (zero-wait memory); 1.5 with flash wait states (5 WS at
#: 168 MHz, partly hidden by the prefetch / ART cache), soft-double calls and FPU stalls
CPI_BEST, CPI_FLASH = 1.0, 1.5

#: AUV_ROW data[] indices (shared.toml [pil_row], the firmware's generated header)
from autopilot.params import SHARED  # noqa: E402

ROW_TICKS, ROW_STACK, ROW_VAL_TICKS, ROW_HAS_DIAG = (
    SHARED.pil_row[n] for n in ("STEP_TICKS", "STACK_MAX", "VALIDATE_TICKS", "HAS_DIAG"))

HEAP_SYMBOLS = ("_sbrk", "_sbrk_r", "malloc", "_malloc_r", "free", "_free_r", "realloc", "calloc")


# ---- QEMU -----------------------------------------------------------------------------------
def qemu_command(elf: Path = ELF, icount: bool = False) -> list[str]:
    """The bridge's QEMU command line (:func:`sim_plant.processes.pil.qemu_argv`), with ``-icount
    shift=0,sleep=off`` for instruction counts."""
    return qemu_argv(elf, icount_shift=0 if icount else None)


class PilQemu:
    """The firmware in QEMU, driven over its UART (stdin / stdout pipes): MAVLink frames in,
    parsed messages out (with the host's receive time), a wall-time limit after which QEMU is
    killed. Use as a context manager; :meth:`close` always kills QEMU."""

    def __init__(self, elf: Path = ELF, icount: bool = False, timeout_s: float = 60.0) -> None:
        from pymavlink.dialects.v20 import common as mavlink

        self.mavlink = mavlink
        self.cmd = qemu_command(elf, icount)
        self.p = subprocess.Popen(self.cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, bufsize=0)
        self.q: queue.Queue[tuple[float, Any]] = queue.Queue()
        self.raw = bytearray()  # every byte QEMU wrote to stdout
        self.eof = False
        self._encoders: dict[tuple[int, int], Any] = {}
        self._killer = threading.Timer(timeout_s, self.kill)
        self._killer.daemon = True
        self._killer.start()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        parser = self.mavlink.MAVLink(None)
        parser.robust_parsing = True
        fd = self.p.stdout.fileno()
        while True:
            try:
                b = os.read(fd, 65536)
            except OSError:
                break
            if not b:
                break
            now = time.monotonic()
            self.raw += b
            for m in parser.parse_buffer(b) or []:
                if m.get_type() != "BAD_DATA":
                    self.q.put((now, m))
        self.q.put((time.monotonic(), None))

    def encoder(self, sysid: int = 1, compid: int = 25):
        """pymavlink's encoder for frames from (sysid, compid) (the plant: 1, 25)."""
        key = (sysid, compid)
        if key not in self._encoders:
            self._encoders[key] = self.mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        return self._encoders[key]

    def pack(self, msg, sysid: int = 1, compid: int = 25) -> bytes:
        """The MAVLink 2 frame of a pymavlink message from (sysid, compid)."""
        return msg.pack(self.encoder(sysid, compid))

    def send(self, data: bytes) -> None:
        """Write bytes to the UART (unchanged, in order)."""
        self.p.stdin.write(data)
        self.p.stdin.flush()

    def send_msg(self, msg, sysid: int = 1, compid: int = 25) -> bytes:
        data = self.pack(msg, sysid, compid)
        self.send(data)
        return data

    def recv(self, timeout: float) -> tuple[float, Any] | None:
        """The next (receive time, message), None on timeout or after the end of the output."""
        if self.eof:
            return None
        try:
            t, m = self.q.get(timeout=max(0.0, timeout))
        except queue.Empty:
            return None
        if m is None:
            self.eof = True
            return None
        return t, m

    def wait_for(self, pred: Callable[[Any], bool], timeout: float) -> tuple[Any, list]:
        """Messages until one satisfies pred: (that message or None on timeout, all seen)."""
        end = time.monotonic() + timeout
        seen: list = []
        while True:
            r = self.recv(end - time.monotonic())
            if r is None:
                return None, seen
            seen.append(r[1])
            if pred(r[1]):
                return r[1], seen

    def collect(self, duration: float) -> list[tuple[float, Any]]:
        """Everything received during ``duration`` seconds."""
        end = time.monotonic() + duration
        out = []
        while True:
            r = self.recv(end - time.monotonic())
            if r is None:
                return out
            out.append(r)

    def wait_exit(self, timeout: float) -> int | None:
        """QEMU's exit status, None if it is still running after ``timeout``."""
        try:
            return self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()

    def close(self) -> str:
        """Kill QEMU (if running), reap it; its stderr."""
        self._killer.cancel()
        self.kill()
        self.p.wait(10)
        self._reader.join(5)
        err = self.p.stderr.read().decode(errors="replace")
        for f in (self.p.stdin, self.p.stdout, self.p.stderr):
            try:
                f.close()
            except OSError:
                pass
        return err

    def __enter__(self) -> PilQemu:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---- the image ------------------------------------------------------------------------------
def build() -> None:
    """make -C firmware_c pil (:func:`sim_plant.processes.pil.build_image`; raises PilError, a
    RuntimeError, on failure or a missing tool)."""
    build_image()


@dataclass
class ImageFigures:
    """Sizes of a linked image [bytes]."""

    sections: dict[str, int]
    flash: int  # text + data (the vector table, code, constants, .data's load image)
    ram: int  # data + bss + stack reserve
    stack_reserve: int
    heap_symbols: list[str]


def image_figures(elf: Path = ELF) -> ImageFigures:
    """arm-none-eabi-size -A of the image, its stack reserve and any heap symbol (nm)."""
    out = subprocess.run(["arm-none-eabi-size", "-A", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    sec = {}
    for line in out.splitlines():
        f = line.split()
        if len(f) == 3 and f[1].isdigit() and f[0].startswith("."):
            sec[f[0]] = int(f[1])
    flash = sum(v for k, v in sec.items()
                if k in (".isr_vector", ".text", ".ARM.extab", ".ARM.exidx", ".data"))
    ram = sec.get(".data", 0) + sec.get(".bss", 0) + sec.get(".stack", 0)
    syms = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True,
                          check=True).stdout
    names = {ln.split()[-1]: ln.split()[0] for ln in syms.splitlines() if len(ln.split()) >= 2}
    heap = [s for s in HEAP_SYMBOLS if s in names]
    reserve = int(names["__stack_top"], 16) - int(names["__stack_bottom"], 16)
    return ImageFigures(sec, flash, ram, reserve, heap)


_FN = re.compile(r"^([0-9a-f]+) <(.+)>:$")
_INSN = re.compile(r"^\s*([0-9a-f]+):\s+(\S+)\s*(.*)$")
_CALL = re.compile(r"^[0-9a-f]+ <([^+>]+)>$")


def _reglist_count(s: str) -> int:
    """Registers in an ARM register list "{r4, r5, d8-d9}" (ranges expanded)."""
    n = 0
    for part in s.strip("{} ").split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-")
            n += int(b[1:]) - int(a[1:]) + 1
        elif part:
            n += 1
    return n


def static_stack(elf: Path = ELF) -> dict[str, Any]:
    """Worst stack depth of the image from its disassembly [bytes]: per function the bytes its
    prologue takes (push / stmdb sp! / vpush / sub sp), the calls (bl, and b to another
    function: a tail call, counted as a nested call, which over-estimates), the one indirect call
    of the core (auv_path_frame's derivs pointer: the worst *_derivs); the longest chain from
    Reset_Handler, plus one exception frame with the FP context (SysTick: 26 words + alignment,
    108 B) and the SysTick handler. Conservative: every push of a function is counted, also on
    paths that exclude each other. Indirect calls of the mavgen parser (signing callbacks) are
    not followed: the firmware has no signing (status.signing is NULL)."""
    dis = subprocess.run(["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", str(elf)],
                         capture_output=True, text=True, check=True).stdout
    frame: dict[str, int] = {}
    calls: dict[str, set[str]] = {}
    indirect: set[str] = set()
    fn = None
    for line in dis.splitlines():
        m = _FN.match(line)
        if m:
            fn = m.group(2)
            frame[fn] = 0
            calls[fn] = set()
            continue
        m = _INSN.match(line)
        if not m or fn is None:
            continue
        op, args = m.group(2), m.group(3).split(";")[0].split("@")[0].strip()
        if op in ("push", "push.w", "vpush"):
            regs = _reglist_count(args)
            frame[fn] += regs * (8 if "d" in args and op == "vpush" else 4)
        elif op in ("stmdb", "stmdb.w") and args.startswith("sp!"):
            frame[fn] += 4 * _reglist_count(args.split(",", 1)[1])
        elif op in ("sub", "sub.w", "subw") and re.match(r"sp, (sp, )?#\d+", args):
            frame[fn] += int(args.split("#")[1].split()[0])
        elif op in ("bl", "b", "b.w", "b.n"):
            c = _CALL.match(args)
            if c and c.group(1) != fn:
                calls[fn].add(c.group(1))
        elif op == "blx" and args.startswith("r"):
            indirect.add(fn)
    derivs = [f for f in frame if f.endswith("_derivs")]
    if "auv_path_frame" in calls:
        calls["auv_path_frame"] |= set(derivs)

    memo: dict[str, tuple[int, list[str]]] = {}

    def depth(f: str, stack: tuple[str, ...] = ()) -> tuple[int, list[str]]:
        if f in memo:
            return memo[f]
        best, path = 0, []
        for c in calls.get(f, ()):
            if c in stack or c not in frame:
                continue
            d, p = depth(c, stack + (f,))
            if d > best:
                best, path = d, p
        memo[f] = (frame.get(f, 0) + best, [f, *path])
        return memo[f]

    d_main, chain = depth("Reset_Handler")
    exc = 108 + depth("SysTick_Handler")[0]
    return {"bytes": d_main + exc, "thread": d_main, "exception": exc, "chain": chain,
            "frames": {f: frame[f] for f in chain},
            "unfollowed_indirect": sorted(indirect - {"auv_path_frame"})}


def stack_usage_su(limit: int = 12) -> list[tuple[str, int]]:
    """The largest -fstack-usage frames of the image's objects (build/pil/*.su, core/*.su)."""
    rows = []
    for su in sorted(PIL_BUILD.glob("*.su")) + sorted((PIL_BUILD / "core").glob("*.su")):
        if su.stem == "main_bench":
            continue
        for line in su.read_text().splitlines():
            f = line.split("\t")
            if len(f) >= 2:
                rows.append((f[0].rsplit(":", 1)[-1] + f"  ({su.name})", int(f[1])))
    rows.sort(key=lambda r: -r[1])
    return rows[:limit]


# ---- the flight -----------------------------------------------------------------------------
@dataclass
class Flight:
    """One lockstep flight: per step the AUV_ROW figures and the command."""

    step_ticks: list[int]
    val_ticks: list[int]
    stack_max: int
    commands: list[float]
    z_e: list[float]
    wall_s: float
    report: dict[str, int]


def fly_case1(duration_s: float = 60.0, elf: Path = BENCH_ELF, icount: bool = True,
              timeout_s: float = 900.0) -> Flight:
    """Case I in lockstep through the firmware (see the module doc). Raises RuntimeError when
    the firmware does not answer a sample within 5 s or does not end with status 0."""
    from autopilot import Params
    from autopilot.runtime import mavlink_codec as mc
    from autopilot.vehicle import load_vehicle
    from sim_plant.models.plant import Plant

    p = Params()
    h = p.derived.h
    plant = Plant(load_vehicle(), disturbance_scale=1.0, fin_limit=True)
    ps = plant.initial(-4.0, 15.0, 0.0)
    n = int(round(duration_s / h))
    ticks: list[int] = []
    vticks: list[int] = []
    cmds: list[float] = []
    z_e: list[float] = []
    stack = 0
    t_wall = time.monotonic()
    with PilQemu(elf, icount=icount, timeout_s=timeout_s) as fw:
        hb, _ = fw.wait_for(lambda m: m.get_type() == "HEARTBEAT", 20.0)
        if hb is None:
            raise RuntimeError("no boot heartbeat from the firmware")
        for k in range(n):
            tu = mc.time_usec_of(k, h)
            fw.send(fw.pack(mc.fin_status_message(tu, ps.delta))
                    + fw.pack(mc.odometry_message(tu, *ps[:6])))
            cmd = row = None
            end = time.monotonic() + 5.0
            while row is None:
                r = fw.recv(end - time.monotonic())
                if r is None:
                    raise RuntimeError(f"no answer to the sample at k = {k}")
                m = r[1]
                if m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == tu and m.flags:
                    cmd = m.controls[0]
                elif m.get_type() == "DEBUG_FLOAT_ARRAY" and m.time_usec == tu:
                    row = m.data
            if cmd is None:
                raise RuntimeError(f"the row came before the command at k = {k}")
            ticks.append(int(row[ROW_TICKS]))
            vticks.append(int(row[ROW_VAL_TICKS]))
            stack = max(stack, int(row[ROW_STACK]))
            cmds.append(cmd)
            z_e.append(row[4])
            ps = plant.advance(k * h, ps, cmd, h)
        fw.send(fw.pack(fw.mavlink.MAVLink_heartbeat_message(
            fw.mavlink.MAV_TYPE_SUBMARINE, fw.mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            fw.mavlink.MAV_STATE_POWEROFF, 3)))
        report: dict[str, int] = {}
        rc = None
        end = time.monotonic() + 20.0
        while time.monotonic() < end:
            r = fw.recv(0.5)
            if r is None:
                rc = fw.wait_exit(0.1)
                if rc is not None or fw.eof:
                    break
                continue
            if r[1].get_type() == "NAMED_VALUE_INT":
                report[r[1].name] = r[1].value
        rc = fw.wait_exit(10.0)
        if rc != 0:
            raise RuntimeError(f"QEMU ended with status {rc}")
    return Flight(ticks, vticks, stack, cmds, z_e, time.monotonic() - t_wall, report)


def fly_3d(duration_s: float = 20.0, elf: Path = BENCH3_ELF, icount: bool = True,
           path: str = PATH3, timeout_s: float = 900.0) -> Flight:
    """The 3-D lockstep flight through the 3-D image (the 6-DOF plant, sim_plant.models.plant6,
    integrated here with both commands; the path message first; each sample as auv-plant
    --model 6dof sends it: ACTUATOR_OUTPUT_STATUS with both angles, then the 6-DOF ODOMETRY).
    The Flight's step counts are auv_step3's. Raises RuntimeError as :func:`fly_case1`."""
    from autopilot import Params
    from autopilot.runtime import mavlink3d as m3
    from autopilot.runtime import mavlink_codec as mc
    from autopilot.vehicle6 import load_vehicle6
    from sim_plant.closed_loop3 import start_state
    from sim_plant.models.plant6 import Plant6
    from sim_plant.processes.pil import PATH_ARRAY_ID, path_numbers
    from sim_plant.run_spec import spec3_from_scenario
    from sim_plant.scenario import Scenario

    scen = Scenario(model="6dof", path=path, duration_s=duration_s)
    spec = spec3_from_scenario(scen)
    p = Params()
    h = p.derived.h
    plant = Plant6(load_vehicle6(), disturbance_scale=1.0, fin_limit=True)
    ps = plant.initial(*start_state(spec, p))
    n = int(round(duration_s / h))
    ticks: list[int] = []
    vticks: list[int] = []
    cmds: list[float] = []
    z_e: list[float] = []
    stack = 0
    t_wall = time.monotonic()
    with PilQemu(elf, icount=icount, timeout_s=timeout_s) as fw:
        hb, _ = fw.wait_for(lambda m: m.get_type() == "HEARTBEAT", 20.0)
        if hb is None:
            raise RuntimeError("no boot heartbeat from the firmware")
        nums = list(path_numbers(scen))
        fw.send(fw.pack(fw.mavlink.MAVLink_debug_float_array_message(
            0, b"AUV_PATH", PATH_ARRAY_ID, nums + [0.0] * (58 - len(nums)))))
        ans, _ = fw.wait_for(lambda m: m.get_type() == "NAMED_VALUE_INT"
                             and m.name == "PATH_SEGS", 10.0)
        if ans is None or ans.value < 1:
            raise RuntimeError(f"the 3-D image did not take the path ({ans})")
        for k in range(n):
            tu = mc.time_usec_of(k, h)
            tk = k * h
            ug, vg, wg = plant.ground_velocity(tk, ps)
            fw.send(fw.pack(m3.fin_status2_message(tu, ps.de, ps.dr))
                    + fw.pack(m3.odometry6_message(tu, ps.x, ps.y, ps.z, ps.phi, ps.theta,
                                                   ps.psi, ug, vg, wg, ps.p, ps.q, ps.r)))
            cmd = row = None
            end = time.monotonic() + 5.0
            while row is None:
                r = fw.recv(end - time.monotonic())
                if r is None:
                    raise RuntimeError(f"no answer to the sample at k = {k}")
                m = r[1]
                if m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == tu and m.flags:
                    cmd = (m.controls[0], m.controls[1])
                elif m.get_type() == "DEBUG_FLOAT_ARRAY" and m.time_usec == tu:
                    row = m.data
            if cmd is None:
                raise RuntimeError(f"the row came before the command at k = {k}")
            ticks.append(int(row[ROW_TICKS]))
            vticks.append(int(row[ROW_VAL_TICKS]))
            stack = max(stack, int(row[ROW_STACK]))
            cmds.append(cmd[0])
            z_e.append(row[4])
            ps = plant.advance(tk, ps, cmd, h)
        fw.send(fw.pack(fw.mavlink.MAVLink_heartbeat_message(
            fw.mavlink.MAV_TYPE_SUBMARINE, fw.mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            fw.mavlink.MAV_STATE_POWEROFF, 3)))
        rc = fw.wait_exit(20.0)
        if rc != 0:
            raise RuntimeError(f"QEMU ended with status {rc}")
    return Flight(ticks, vticks, stack, cmds, z_e, time.monotonic() - t_wall, {})


def print_flight3(f: Flight, fig: ImageFigures) -> bool:
    """The 3-D flight's figures (auv_step3); True when the CPU goal and the stack bound hold."""
    insn = [t * INSN_PER_TICK for t in f.step_ticks]
    vinsn = [t * INSN_PER_TICK for t in f.val_ticks]
    med, p99, mx = statistics.median(insn), percentile(insn, 0.99), max(insn)
    period = TARGET_HZ / 200.0
    print(f"== 3-D lockstep flight ({PATH3}): {len(insn)} steps in {f.wall_s:.1f} s wall, QEMU "
          f"-icount shift=0,sleep=off, {BENCH3_ELF.name} ==")
    print(f"instructions per auv_step3: median {med:.0f}, p99 {p99:.0f}, max {mx:.0f}")
    print(f"6-DOF sample validation in double (quat_to_euler: asin, 2 atan2): median "
          f"{statistics.median(vinsn):.0f}, max {max(vinsn)} instructions")
    ok = True
    for cpi in (CPI_BEST, CPI_FLASH):
        shares = [v * cpi / period for v in (med, p99, mx)]
        ok = ok and (shares[2] < CPU_GOAL or cpi != CPI_FLASH)
        print(f"CPU share at CPI {cpi}: median {100 * shares[0]:.2f} %, p99 "
              f"{100 * shares[1]:.2f} %, max {100 * shares[2]:.2f} %   goal max < 5 %: "
              f"{_pf(shares[2] < CPU_GOAL)}; + validation max {100 * max(vinsn) * cpi / period:.2f} %")
    print(f"stack high-water mark: {f.stack_max} B of {fig.stack_reserve} B")
    return ok and f.stack_max < fig.stack_reserve


def host_reference(duration_s: float) -> float | None:
    """Final z_e [m] of the same Case I closed loop in process with the host's float build of
    the core (autopilot.ccore, float) through the link's float32 encodings; None when the host
    library cannot be built."""
    try:
        from autopilot.ccore import make_c_step
        from autopilot.record import LOG_COLUMNS
        from autopilot.runtime.mavlink_codec import float32_command, float32_measurement
        from sim_plant.closed_loop import RunSpec, run

        r = run(RunSpec(duration_s=duration_s, step_fn=lambda cfg: make_c_step(cfg, "float"),
                        encode=float32_measurement, encode_cmd=float32_command))
    except (RuntimeError, OSError) as exc:
        print(f"  (host float reference not run: {exc})")
        return None
    return float(r.data[-1, LOG_COLUMNS.index("z_e")])


def percentile(v: Iterable[float], q: float) -> float:
    """The q-quantile (0..1) of v, nearest rank (an element of v: repeatable)."""
    s = sorted(v)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def _pf(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def print_static(fig: ImageFigures, st: dict[str, Any]) -> bool:
    """Print the image figures; True when the size goals and the no-heap rule hold."""
    s = fig.sections
    print(f"== image {ELF.relative_to(ROOT)} (arm-none-eabi-size -A) ==")
    for k in (".isr_vector", ".text", ".ARM.exidx", ".data", ".bss", ".stack"):
        if k in s:
            print(f"  {k:<12} {s[k]:>7} B")
    ok_f, ok_r, ok_h = fig.flash < FLASH_GOAL, fig.ram < RAM_GOAL, not fig.heap_symbols
    print(f"flash (text + data, with the MAVLink library): {fig.flash} B = {fig.flash / 1024:.1f} "
          f"KiB   goal < 64 KiB: {_pf(ok_f)}")
    print(f"static RAM (data + bss + stack reserve {fig.stack_reserve} B): {fig.ram} B = "
          f"{fig.ram / 1024:.1f} KiB   goal < 16 KiB: {_pf(ok_r)}")
    print(f"heap: {'none (no malloc / _sbrk linked)' if ok_h else fig.heap_symbols}: {_pf(ok_h)}")
    print("== stack, static (disassembly of the image: prologues and calls) ==")
    print(f"  worst chain {st['bytes']} B = thread {st['thread']} B + SysTick exception "
          f"{st['exception']} B (FP context frame 108 B + handler) of the {fig.stack_reserve} B "
          f"reserve: {_pf(st['bytes'] < fig.stack_reserve)}")
    print("  " + " -> ".join(f"{f} {st['frames'][f]}" for f in st["chain"]))
    if st["unfollowed_indirect"]:
        print(f"  indirect calls not followed: {', '.join(st['unfollowed_indirect'])} "
              "(the mavgen parser's signing callbacks: no signing in this firmware)")
    print("== largest frames (-fstack-usage, bytes) ==")
    for name, b in stack_usage_su():
        print(f"  {b:>5}  {name}")
    return ok_f and ok_r and ok_h


def print_flight(f: Flight, fig: ImageFigures) -> bool:
    """Print the flight's figures; True when the CPU goal and the stack bound hold."""
    insn = [t * INSN_PER_TICK for t in f.step_ticks]
    vinsn = [t * INSN_PER_TICK for t in f.val_ticks]
    med, p99, mx = statistics.median(insn), percentile(insn, 0.99), max(insn)
    period = TARGET_HZ / 200.0  # cycles per 5 ms
    print(f"== Case I lockstep flight: {len(insn)} steps ({len(insn) / 200:.1f} s at 200 Hz) in "
          f"{f.wall_s:.1f} s wall, QEMU -icount shift=0,sleep=off ==")
    ref = host_reference(len(f.z_e) / 200.0)
    ref_s = f", the host's float build in process: {abs(ref):.4f} m" if ref is not None else ""
    print(f"  final |z_e| {abs(f.z_e[-1]):.4f} m{ref_s}; peak |delta_c| "
          f"{max(map(abs, f.commands)):.4f} rad")
    print(f"instructions per auv_step (SysTick counts x {INSN_PER_TICK}, resolution "
          f"{INSN_PER_TICK}): median {med:.0f}, p99 {p99:.0f}, max {mx:.0f}, min {min(insn)}, "
          f"first step {insn[0]}")
    top = sorted({v: insn.count(v) for v in set(insn)}.items(), key=lambda kv: -kv[1])[:4]
    print("  most frequent counts: " + ", ".join(f"{v} ({100 * c / len(insn):.1f} %)"
                                                 for v, c in top)
          + " (the bench image starts each step right after a SysTick interrupt: none inside)")
    print(f"sample validation in double (newlib soft double, atan2, round; outside auv_step): "
          f"median {statistics.median(vinsn):.0f}, max {max(vinsn)} instructions")
    ok = True
    for cpi in (CPI_BEST, CPI_FLASH):
        shares = [v * cpi / period for v in (med, p99, mx)]
        good = shares[2] < CPU_GOAL
        if cpi == CPI_FLASH:
            ok = ok and good
        print(f"CPU share of the 5 ms period on a 168 MHz M4F at CPI {cpi}: median "
              f"{100 * shares[0]:.2f} %, p99 {100 * shares[1]:.2f} %, max {100 * shares[2]:.2f} "
              f"%   goal max < 5 %: {_pf(good)}")
        vshare = max(vinsn) * cpi / period
        print(f"  + the double validation: max {100 * vshare:.2f} %")
    ok_s = f.stack_max < fig.stack_reserve
    print(f"stack high-water mark (painted, measured in the flight): {f.stack_max} B of the "
          f"{fig.stack_reserve} B reserve: {_pf(ok_s)}")
    if f.report:
        print("final report: " + ", ".join(f"{k} {v}" for k, v in f.report.items()))
    return ok and ok_s



def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--static", action="store_true", help="image figures only (no QEMU)")
    ap.add_argument("--duration", type=float, default=60.0, help="flight time [s] (Case I: 60)")
    ap.add_argument("--repeat", type=int, default=1, help="fly this many times, compare counts")
    ap.add_argument("--no-build", action="store_true", help="do not run make pil first")
    ap.add_argument("--3d", dest="three_d", action="store_true",
                    help="the 3-D image: its sizes and the lawnmower flight (auv_step3)")
    a = ap.parse_args(argv)
    if a.three_d:
        if not a.no_build:
            build()
        fig = image_figures(ELF3)
        s = fig.sections
        ok = fig.flash < FLASH_GOAL and not fig.heap_symbols
        print(f"== 3-D image {ELF3.relative_to(ROOT)} ==")
        print(f"flash (text + data, with the MAVLink library): {fig.flash} B = "
              f"{fig.flash / 1024:.1f} KiB   goal < 64 KiB: {_pf(fig.flash < FLASH_GOAL)}")
        print(f"static RAM (data {s.get('.data', 0)} + bss {s.get('.bss', 0)} + stack reserve "
              f"{fig.stack_reserve} B): {fig.ram} B = {fig.ram / 1024:.1f} KiB (the 2-D "
              f"image's goal < 16 KiB: {_pf(fig.ram < RAM_GOAL)})")
        print(f"heap: {'none' if not fig.heap_symbols else fig.heap_symbols}")
        if a.static:
            return 0 if ok else 1
        ok = print_flight3(fly_3d(a.duration if a.duration != 60.0 else 20.0), fig) and ok
        return 0 if ok else 1
    if not a.no_build:
        build()
    fig = image_figures(ELF)
    ok = print_static(fig, static_stack(ELF))
    if a.static:
        return 0 if ok else 1
    flights = [fly_case1(a.duration) for _ in range(max(1, a.repeat))]
    ok = print_flight(flights[0], fig) and ok
    if len(flights) > 1:
        f0 = flights[0]
        same = all(f.step_ticks == f0.step_ticks and f.val_ticks == f0.val_ticks
                   and f.commands == f0.commands for f in flights[1:])
        for f in flights[1:]:
            print(f"  steps with another count: {sum(a != b for a, b in zip(f.step_ticks, f0.step_ticks, strict=True))}, "
                  f"validations: {sum(a != b for a, b in zip(f.val_ticks, f0.val_ticks, strict=True))}, "
                  f"commands: {sum(a != b for a, b in zip(f.commands, f0.commands, strict=True))}")
        print(f"repeatable: {len(flights)} flights, identical step counts and commands: "
              f"{_pf(same)}")
        ok = ok and same
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
