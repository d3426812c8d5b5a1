"""The autopilot firmware on QEMU mps2-an386 (firmware_c/targets/mps2-an386): the UART protocol
(the contract with the host bridge sim_plant/processes/pil.py), the watchdog, the end of a run and the
image's goals. QEMU is driven directly over pipes with pymavlink-encoded frames
(tools/bench_pil.py's :class:`PilQemu`), always with a wall-time limit and always killed.

Under ``AUV_CI_STRICT=1`` a missing arm-none-eabi-gcc, qemu-system-arm or pymavlink fails."""

from __future__ import annotations

import importlib.util
import math
import random
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autopilot import Params, core
from autopilot.params import SHARED
from autopilot.runtime import mavlink_codec as mc
from tests.support.require import needs_module, needs_tool

ROOT = Path(__file__).resolve().parents[2]
FW = ROOT / "firmware_c"

_spec = importlib.util.spec_from_file_location("bench_pil", ROOT / "tools" / "bench_pil.py")
bench_pil = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("bench_pil", bench_pil)  # (dataclasses look their module up there)
_spec.loader.exec_module(bench_pil)
PilQemu = bench_pil.PilQemu

R = SHARED.pil_row  # the AUV_ROW layout (shared.toml [pil_row])
H = 1.0 / Params().ctrl_rate_hz
TMO_S = Params().fs_sens_tmo_s
#: the first neutral command may come this much after FS_SENS_TMO_S of host wall time: QEMU's
#: virtual clock runs on host time (no -icount), the samples take ~15 ms to get through the
#: UART (one byte per QEMU main-loop turn) and the host may be loaded (2 cores, pytest -n)
WDG_MARGIN_S = 0.25
#: the firmware's core (newlib's float libm: sinf, cosf, expf, atan2f) against the host's float
#: build (glibc's libm): a libm result may differ in its last bit, which the law carries to the
#: command and the adaptive estimates integrate from step to step; measured on the 7 samples
#: below: the first command 2 ulps (4e-9 rad) apart, the seventh 6e-8 rad, so 1e-5 rad
#: (relative above 1 rad) is 100 times the difference and far below any control effect
CMD_RTOL = 1e-5


@pytest.fixture(scope="module")
def image() -> Path:
    """make -C firmware_c pil (the flight image)."""
    needs_tool("arm-none-eabi-gcc", "arm-none-eabi-gcc is not installed (firmware_c/setup.sh)")
    needs_tool("qemu-system-arm", "qemu-system-arm is not installed (firmware_c/setup.sh)")
    needs_module("pymavlink")
    r = subprocess.run(["make", "-C", str(FW), "pil"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0 and "SKIP" not in r.stdout, r.stdout[-3000:] + r.stderr[-3000:]
    assert bench_pil.ELF.exists()
    return bench_pil.ELF


def _boot(fw: PilQemu) -> None:
    hb, seen = fw.wait_for(lambda m: m.get_type() == "HEARTBEAT", 10.0)
    assert hb is not None, f"no boot heartbeat ({seen})"
    assert (hb.type, hb.autopilot, hb.system_status) == (
        fw.mavlink.MAV_TYPE_SUBMARINE, fw.mavlink.MAV_AUTOPILOT_GENERIC,
        fw.mavlink.MAV_STATE_ACTIVE)
    assert hb.base_mode == (fw.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                            | fw.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)


def _odo(tu: int, x: float = 0.0, z: float = 20.2, theta: float = 0.0, u: float = 1.5,
         w: float = 0.0, q: float = 0.0):
    return mc.odometry_message(tu, x, z, theta, u, w, q)


def _answers(fw: PilQemu, wait: float) -> list:
    """The lockstep answers (HIL_ACTUATOR_CONTROLS with flags LOCKSTEP) and AUV_ROW messages
    received within ``wait`` seconds (not the watchdog's neutral commands)."""
    return [m for _, m in fw.collect(wait)
            if (m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.flags == 1)
            or m.get_type() == "DEBUG_FLOAT_ARRAY"]


def _step(fw: PilQemu, msg, sysid: int = 1, compid: int = 25, wait: float = 3.0):
    """Send a sample, return (command message, row message) of its answer."""
    fw.send_msg(msg, sysid, compid)
    cmd, seen = fw.wait_for(lambda m: m.get_type() == "HIL_ACTUATOR_CONTROLS"
                            and m.time_usec == msg.time_usec, wait)
    assert cmd is not None, f"no answer to time_usec {msg.time_usec}: {seen}"
    row, seen = fw.wait_for(lambda m: m.get_type() == "DEBUG_FLOAT_ARRAY", 0.5)
    return cmd, row


def _report(fw: PilQemu, timeout: float = 5.0) -> dict[str, int]:
    """Send POWEROFF; the final NAMED_VALUE_INTs; QEMU must exit with status 0."""
    mav = fw.mavlink
    fw.send_msg(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_INVALID,
                                              0, 0, mav.MAV_STATE_POWEROFF, 3))
    out: dict[str, int] = {}
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        r = fw.recv(0.2)
        if r is None:
            if fw.eof:
                break
            continue
        if r[1].get_type() == "NAMED_VALUE_INT":
            assert (r[1].get_srcSystem(), r[1].get_srcComponent()) == (1, 1)
            out[r[1].name] = r[1].value
    assert fw.wait_exit(5.0) == 0
    return out


def _host_float_steps(samples: list[tuple[int, tuple]]) -> list[float]:
    """The host's float build (autopilot.ccore, float) on the samples as the link delivers them
    (float32 fields, t = k h), the commands."""
    ccore = pytest.importorskip("autopilot.ccore")
    cfg = core.make_config(Params())
    step = ccore.make_c_step(cfg, "float")
    st = core.initial_state(cfg)
    out = []
    for tu, (x, z, th, u, w, q) in samples:
        k = int(round(tu / (H * 1e6)))
        m = mc.float32_measurement(core.Measurement(k * H, x, z, th, u, w, q))
        st, o = step(cfg, st, m)
        out.append(mc.f32(o.delta_c))
    return out


def test_boot_step_repeat_stale_invalid_and_poweroff(image: Path) -> None:
    """Boot heartbeat; a valid sample is answered once (the host float build's command) with one
    row; a repeat gets the same answer and no row; a stale sample nothing; a NaN field the held
    command (RX_INVALID); POWEROFF: the final report and exit status 0."""
    samples = [(5000 * (k + 1), (0.1 * k, 20.2 - 0.01 * k, 0.02, 1.5, 0.01, -0.003))
               for k in range(7)]
    host = _host_float_steps(samples)
    with PilQemu(image, timeout_s=30.0) as fw:
        _boot(fw)
        text, _ = fw.wait_for(lambda m: m.get_type() == "STATUSTEXT", 2.0)
        assert text is not None and text.text.startswith("auv firmware ") and \
            text.text.endswith(" up")
        got = []

        def step(i: int) -> None:
            tu, vals = samples[i]
            cmd, row = _step(fw, _odo(tu, *vals))
            assert row is not None and row.name == "AUV_ROW" and row.array_id == 1
            assert row.time_usec == tu
            assert cmd.flags == fw.mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
            assert cmd.mode == (fw.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                                | fw.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            c = cmd.controls[0]
            assert math.isfinite(c) and all(v == 0.0 for v in cmd.controls[1:])
            assert row.data[R['DELTA_C']] == c and row.data[R['STATUS']] == 0.0 and row.data[R['HAS_DIAG']] == 1.0
            assert abs(c - host[i]) <= CMD_RTOL * max(1.0, abs(host[i])), (c, host[i])
            got.append(c)

        for i in range(5):
            step(i)
        # repeat: the same answer, no row
        tu = samples[4][0]
        fw.send_msg(_odo(tu, *samples[4][1]))
        assert [(m.get_type(), m.time_usec, m.controls[0]) for m in _answers(fw, 0.25)] == [
            ("HIL_ACTUATOR_CONTROLS", tu, got[4])]
        step(5)
        # stale: nothing
        fw.send_msg(_odo(samples[4][0], *samples[4][1]))
        assert _answers(fw, 0.25) == []
        step(6)
        print("firmware", got, "host float", host)
        # NaN field: the held command, lockstep, no row
        tu = samples[6][0]
        fw.send_msg(_odo(tu + 5000, math.nan, 20.0))
        assert [(m.get_type(), m.time_usec, m.controls[0]) for m in _answers(fw, 0.25)] == [
            ("HIL_ACTUATOR_CONTROLS", tu + 5000, got[6])]
        # out of the link's limits (shared.toml [link]) and a bad quaternion: invalid too
        fw.send_msg(_odo(tu + 10000, 2e7, 20.0))
        fw.send_msg(_bad_quat(tu + 15000))
        ans = _answers(fw, 0.3)
        assert [(m.get_type(), m.time_usec) for m in ans] == [
            ("HIL_ACTUATOR_CONTROLS", tu + 10000), ("HIL_ACTUATOR_CONTROLS", tu + 15000)]
        rep = _report(fw)
    assert rep["RX_SAMPLE"] == 7 and rep["RX_REPEAT"] == 1 and rep["RX_STALE"] == 1
    assert rep["RX_INVALID"] == 3
    assert tuple(rep) == tuple(sorted(SHARED.pil_counter, key=SHARED.pil_counter.get))  # order
    assert set(rep) >= {"RX_SAMPLE", "RX_REPEAT", "RX_STALE", "RX_INVALID", "RX_FOREIGN",
                        "RX_UNEXP", "RX_BADCRC", "RX_UNSUPP", "RX_FINSTAT", "WDG_TRIPS",
                        "STACK_MAX", "STEP_TICKS"}


def _bad_quat(tu: int):
    """An ODOMETRY whose quaternion has |norm^2 - 1| = 0.01 > link.QUAT_NORM2_TOL."""
    m = _odo(tu)
    m.q = [math.sqrt(1.01), 0.0, 0.0, 0.0]
    return m


def test_bad_input_is_counted_and_the_next_sample_answered(image: Path) -> None:
    """Bad CRC, random garbage (with start bytes 0xFD in it) between frames, a foreign sysid,
    MAVLink 1, another message id, DISTANCE_SENSOR, fin status: counted, never answered; the
    next valid sample is answered, also one swallowed by a false frame start. Bytes 0x00 0x01 0x03 0x0A 0x0D 0x11 0x13 0x1A 0xFD go through
    -serial stdio unchanged both ways (time_usec is echoed)."""
    rnd = random.Random(7)
    with PilQemu(image, timeout_s=30.0) as fw:
        mav = fw.mavlink
        _boot(fw)
        # every control byte a terminal would interpret, in the 8 bytes of time_usec
        tu = int.from_bytes(bytes([0x00, 0x01, 0xFD, 0x0A, 0x0D, 0x11, 0x03, 0x00]), "little")
        tu -= tu % 5000
        assert {0x0A, 0x0D} <= set(tu.to_bytes(8, "little"))
        cmd, row = _step(fw, _odo(tu))
        assert cmd.time_usec == tu and row.time_usec == tu
        good = bytearray(fw.pack(_odo(tu + 5000)))
        good[-1] ^= 0xFF  # bad CRC
        fw.send(bytes(good))
        garbage = bytes(rnd.randrange(256) for _ in range(300)) + b"\xfd\x20\x00\x00"
        fw.send(garbage)
        fw.send_msg(_odo(tu + 5000), sysid=7)  # foreign
        fw.send_msg(_odo(tu + 5000), compid=1)  # foreign (the autopilot's own id)
        fw.send(_mavlink1_heartbeat(mav))  # MAVLink 1
        fw.send_msg(mav.MAVLink_system_time_message(1, 2))  # another message id
        fw.send_msg(mav.MAVLink_distance_sensor_message(100, 30, 5000, 500, 1, 0, 25, 0))
        fw.send_msg(mc.fin_status_message(tu, 0.1))
        fw.send_msg(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SUBMARINE, 0, 0, 0,
                                                  mav.MAV_STATE_ACTIVE, 3))
        assert _answers(fw, 0.3) == []
        cmd, row = _step(fw, _odo(tu + 5000), wait=3.0)  # after the garbage's 0xFD frame
        assert math.isfinite(cmd.controls[0]) and row is not None
        # a start byte with the longest length right before a sample swallows it: the frame,
        # left incomplete, is given up after 200 ms of silence and the sample found again
        t0 = time.monotonic()
        fw.send(b"\xfd\xff\x00\x00")
        cmd, row = _step(fw, _odo(tu + 10000), wait=3.0)
        print(f"sample behind a false start byte answered after {time.monotonic() - t0:.3f} s")
        assert row is not None and time.monotonic() - t0 >= 0.2
        rep = _report(fw)
    print(rep)
    assert rep["RX_SAMPLE"] == 3 and rep["RX_BADCRC"] >= 1 and rep["RX_FOREIGN"] == 2
    assert rep["RX_UNEXP"] >= 2 and rep["RX_UNSUPP"] == 1 and rep["RX_FINSTAT"] == 1
    assert rep["RX_HBEAT"] == 1 and rep["RX_UNEXP"] == 2 and rep["RX_GARBAGE"] >= 200 and rep["RX_INVALID"] == 0


def _mavlink1_heartbeat(mav) -> bytes:
    """A valid MAVLink 1 HEARTBEAT frame from the plant's ids (STX 0xFE)."""
    v2 = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SUBMARINE, 0, 0, 0, mav.MAV_STATE_ACTIVE,
                                       3)
    payload = v2.pack(mav.MAVLink(None, srcSystem=1, srcComponent=25))[10:-2]
    payload += bytes(9 - len(payload))  # v1 has no zero truncation
    body = bytes((len(payload), 0, 1, 25, 0)) + payload
    crc = mc.x25crc16(body + bytes((mav.MAVLink_heartbeat_message.crc_extra,)))
    return b"\xfe" + body + crc.to_bytes(2, "little")


def test_watchdog_trips_sends_neutral_at_10hz_and_clears(image: Path) -> None:
    """No new valid sample for FS_SENS_TMO_S after the first: the neutral command (0, flags 0,
    the last sample's time_usec) within FS_SENS_TMO_S + WDG_MARGIN_S of host wall time, then at
    10 Hz, one STATUSTEXT, heartbeats CRITICAL; invalid and repeated samples do not feed it; a
    new valid sample clears it (one STATUSTEXT) and is stepped."""
    with PilQemu(image, timeout_s=30.0) as fw:
        mav = fw.mavlink
        _boot(fw)
        tu = 5000
        for k in range(3):
            tu = 5000 * (k + 1)
            _step(fw, _odo(tu))
        t_last = time.monotonic()
        fw.send_msg(_odo(tu))  # a repeat: answered, does not feed the watchdog
        fw.send_msg(_odo(tu + 5000, math.inf))  # invalid: answered (held), does not feed it
        tu += 5000
        msgs = fw.collect(TMO_S + WDG_MARGIN_S + 0.6)
        neutral = [(t, m) for t, m in msgs if m.get_type() == "HIL_ACTUATOR_CONTROLS"
                   and m.flags == 0]
        assert neutral, [m.get_type() for _, m in msgs]
        first = neutral[0][0] - t_last
        print(f"first neutral command {first:.3f} s after the last valid sample "
              f"(FS_SENS_TMO_S {TMO_S} s)")
        assert TMO_S - 0.05 <= first <= TMO_S + WDG_MARGIN_S
        assert all(m.controls[0] == 0.0 and m.time_usec == tu for _, m in neutral)
        gaps = [b[0] - a[0] for a, b in zip(neutral, neutral[1:], strict=False)]
        assert len(neutral) >= 4 and 0.07 <= statistics.median(gaps) <= 0.13, gaps
        texts = [m.text for _, m in msgs if m.get_type() == "STATUSTEXT"]
        assert texts == [f"watchdog: no valid sample for {round(TMO_S * 1000)} ms, fin neutral"]
        hbs = [m.system_status for _, m in msgs if m.get_type() == "HEARTBEAT"]
        assert hbs and hbs[-1] == mav.MAV_STATE_CRITICAL
        # an invalid sample while tripped: the neutral command, lockstep
        fw.send_msg(_odo(tu + 5000, math.nan))
        held, _ = fw.wait_for(lambda m: m.get_type() == "HIL_ACTUATOR_CONTROLS"
                              and m.flags == 1, 2.0)
        assert held is not None and held.controls[0] == 0.0 and held.time_usec == tu + 5000
        cmd, row = _step(fw, _odo(tu + 10000))
        assert math.isfinite(cmd.controls[0]) and row is not None and row.data[R['STATUS']] == 0.0
        after = fw.collect(0.4)
        assert [m.text for _, m in after if m.get_type() == "STATUSTEXT"] == [
            "watchdog: valid sample, stepping again"]
        assert not [m for _, m in after if m.get_type() == "HIL_ACTUATOR_CONTROLS"
                    and m.flags == 0]
        rep = _report(fw)
    assert rep["WDG_TRIPS"] == 1 and rep["RX_SAMPLE"] == 4 and rep["RX_INVALID"] == 2
    assert rep["RX_REPEAT"] == 1


def test_image_goals(image: Path) -> None:
    """Flash < 64 KiB with the MAVLink library, static RAM (data + bss + stack reserve) < 16 KiB,
    no heap in the image, the painted stack high-water mark of a run below the reserve, and the
    static worst chain (disassembly) within it too."""
    fig = bench_pil.image_figures(image)
    st = bench_pil.static_stack(image)
    print(f"flash {fig.flash} B, RAM {fig.ram} B (stack reserve {fig.stack_reserve} B), "
          f"static stack chain {st['bytes']} B: {' -> '.join(st['chain'])}")
    assert fig.flash < 64 * 1024 and fig.ram < 16 * 1024
    assert fig.heap_symbols == []
    assert st["bytes"] < fig.stack_reserve
    with PilQemu(image, timeout_s=30.0) as fw:
        _boot(fw)
        for k in range(3):  # through the core's first step and steady steps
            _, row = _step(fw, _odo(5000 * (k + 1), -4.0, 15.0))
        used = int(row.data[R['STACK_MAX']])
        rep = _report(fw)
    print(f"stack high-water mark {used} B (final report {rep['STACK_MAX']} B)")
    assert 0 < used <= rep["STACK_MAX"] < fig.stack_reserve
