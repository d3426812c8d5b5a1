"""The C DroneCAN codec (firmware_c/include/dronecan_codec.h, integers only, and the float16
conversion of dronecan_f16.h) against pydronecan: the committed vectors are those pydronecan
gives today (tools/gen_dronecan_vectors.py --check); the cmocka tests that check every vector
(make test-dronecan, plain and under ASan + UBSan); hypothesis-generated transfers encoded by C
and by pydronecan byte for byte, pydronecan's frames decoded by C; and the Cortex-M4F objects:
no floating point in the codec, no soft-double in the conversion.

A missing tool (make, cmocka, arm-none-eabi-gcc) skips here and fails in CI (tests/support/require.py).
"""

from __future__ import annotations

import ctypes
import math
import pathlib
import re
import struct
import subprocess
import sys

import dronecan
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.params import SHARED
from tests.support.require import needs_tool

ROOT = pathlib.Path(__file__).resolve().parents[2]
FW = ROOT / "firmware_c"
GEN = ROOT / "tools" / "gen_dronecan_vectors.py"

E = {name: -e.code for name, e in SHARED.errors.items()}
AC, STATUS, NODE = 1010, 1011, 341


def make(*targets: str) -> str:
    needs_tool("make", "make is not installed (firmware_c/setup.sh)")
    r = subprocess.run(["make", "-C", str(FW), *targets], capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    return r.stdout + r.stderr


# ---- the vectors and the cmocka tests -------------------------------------------------------
def test_vectors_are_up_to_date() -> None:
    r = subprocess.run([sys.executable, str(GEN), "--check"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr


def test_check_fails_on_a_stale_file(tmp_path) -> None:
    stale = tmp_path / "dronecan_frames.txt"
    text = (ROOT / "tests" / "vectors" / "dronecan_frames.txt").read_text()
    stale.write_text(text.replace("expect=PENDING,DC_BAD_CRC", "expect=PENDING,DONE", 1))
    r = subprocess.run([sys.executable, str(GEN), "--check", "--out", str(stale)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1 and "out of date" in r.stderr


def test_vectors_cover_the_brief() -> None:
    lines = (ROOT / "tests" / "vectors" / "dronecan_frames.txt").read_text().splitlines()
    enc = [ln for ln in lines if ln.startswith("encode ")]
    rx = [ln for ln in lines if ln.startswith("rx ")]
    assert len(enc) >= 250 and len(rx) >= 50
    msgs = [re.search(r"msg=(\S+)", ln).group(1) for ln in enc]
    heads = [m.split("/") for m in msgs]
    assert {h[1] for h in heads} >= {"0", "31"} and {h[2] for h in heads} >= {"1", "127"}
    assert {int(h[3]) for h in heads if h[0] == "ST"} == set(range(32))
    assert {int(h[3]) for h in heads if h[0] == "AC"} == set(range(32))
    assert {len(h[4].split(",")) for h in heads if h[0] == "AC"} >= {1, 15}
    ns = [h[4].split(":") for h in heads if h[0] == "NS"]
    assert {(int(x[1]), int(x[2])) for x in ns} >= {(hh, m) for hh in range(4) for m in (0, 1, 7)}
    assert {int(x[0]) for x in ns} >= {0, 2**32 - 1}
    errors = {e for ln in rx for e in re.search(r"expect=(\S+)", ln).group(1).split(",")}
    assert errors >= {"DC_NOT_EXTENDED", "DC_SERVICE_FRAME", "DC_ANONYMOUS_FRAME",
                      "DC_UNKNOWN_TYPE", "DC_BAD_LENGTH", "DC_MISSED_START", "DC_BAD_TOGGLE",
                      "DC_TRANSFER_ID", "DC_BAD_CRC", "DC_PAYLOAD_SHORT", "DC_PAYLOAD_LONG",
                      "DC_ARRAY_LENGTH"}
    for name in errors - {"PENDING", "DONE"}:
        assert name in SHARED.errors, name


def test_error_codes_are_distinct_and_generated() -> None:
    names = [n for n in SHARED.errors if n.startswith("DC_")]
    codes = [SHARED.errors[n].code for n in names]
    assert len(names) == 12 and len(set(codes)) == len(codes)
    header = (FW / "include" / "auv_shared_gen.h").read_text()
    for n in names:
        assert re.search(rf"^#define AUV_E_{n} +{SHARED.errors[n].code} ", header, re.M), n


@pytest.mark.parametrize("target", ["test-dronecan", "sanitize-dronecan"])
def test_cmocka_dronecan(target: str) -> None:
    needs_tool("/usr/include/cmocka.h", "cmocka (libcmocka-dev) is not installed")
    out = make(target)
    print(out[-1500:])
    assert "[  PASSED  ] 6 test(s)." in out and "[  FAILED  ]" not in out
    m = re.search(r"(\d+) transfers \((\d+) frames\) encoded byte for byte", out)
    assert m and int(m.group(1)) >= 250, out[-2000:]
    assert re.search(r"(\d+) receiver sequences", out)


# ---- ctypes binding of the shared library ---------------------------------------------------
u8, u16, u32 = ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint32


class Frame(ctypes.Structure):
    _fields_ = [("id", u32), ("data", u8 * 8), ("len", u8)]


class Command(ctypes.Structure):
    _fields_ = [("actuator_id", u8), ("command_type", u8), ("command_value_f16", u16)]


class ArrayCommand(ctypes.Structure):
    _fields_ = [("n", u8), ("commands", Command * 15)]


class ActuatorStatus(ctypes.Structure):
    _fields_ = [("actuator_id", u8), ("position_f16", u16), ("force_f16", u16),
                ("speed_f16", u16), ("power_rating_pct", u8)]


class NodeStatus(ctypes.Structure):
    _fields_ = [("uptime_sec", u32), ("health", u8), ("mode", u8), ("sub_mode", u8),
                ("vendor_specific_status_code", u16)]


class Msg(ctypes.Union):
    _fields_ = [("array_command", ArrayCommand), ("actuator_status", ActuatorStatus),
                ("node_status", NodeStatus)]


class Transfer(ctypes.Structure):
    _fields_ = [("data_type_id", u16), ("priority", u8), ("source_node_id", u8),
                ("transfer_id", u8), ("msg", Msg)]


RX_BYTES = 4096  # dc_rx_t is opaque here: room to spare (it is 216 B on the host)


@pytest.fixture(scope="module")
def lib():
    needs_tool("make", "make is not installed (firmware_c/setup.sh)")
    from autopilot import ccore

    so = ccore.load("double").so  # built by tests/conftest.py (autopilot.ccore only loads)
    lib = ctypes.CDLL(str(so))
    i8, P, sz = ctypes.c_int8, ctypes.POINTER, ctypes.c_size_t
    for name, cls in (("array_command", ArrayCommand), ("actuator_status", ActuatorStatus),
                      ("node_status", NodeStatus)):
        f = getattr(lib, f"dc_encode_{name}")
        f.restype = i8
        f.argtypes = [P(cls), u8, u8, u8, P(Frame), sz]
    lib.dc_rx_frame.restype = i8
    lib.dc_rx_frame.argtypes = [ctypes.c_void_p, u32, ctypes.c_int, P(u8), sz, P(Transfer)]
    lib.dc_rx_init.argtypes = [ctypes.c_void_p]
    lib.dc_f16_from_f32.restype = u16
    lib.dc_f16_from_f32.argtypes = [ctypes.c_float]
    lib.dc_f16_from_f32_saturated.restype = u16
    lib.dc_f16_from_f32_saturated.argtypes = [ctypes.c_float]
    lib.dc_f32_from_f16.restype = ctypes.c_float
    lib.dc_f32_from_f16.argtypes = [u16]
    return lib


def py_frames(payload, prio, src, tid):
    tr = dronecan.transport.Transfer(transfer_id=tid, source_node_id=src, payload=payload,
                                     transfer_priority=prio)
    return [(f.message_id, bytes(f.bytes)) for f in tr.to_frames()]


def c_frames(lib, name, msg, prio, src, tid):
    buf = (Frame * 9)()
    n = getattr(lib, f"dc_encode_{name}")(ctypes.byref(msg), prio, src, tid, buf, 9)
    assert n > 0, n
    return [(buf[i].id, bytes(buf[i].data[: buf[i].len])) for i in range(n)]


def c_receive(lib, frames):
    """Feed frames to a fresh C receiver: the results and the last transfer."""
    rx = ctypes.create_string_buffer(RX_BYTES)
    lib.dc_rx_init(rx)
    out = Transfer()
    res = []
    for fid, data in frames:
        arr = (u8 * max(1, len(data))).from_buffer_copy(data or b"\0")
        res.append(lib.dc_rx_frame(rx, fid, 1, arr, len(data), ctypes.byref(out)))
    return res, out


def py_receive(frames):
    tm = dronecan.transport.TransferManager()
    done = None
    for fid, data in frames:
        done = tm.receive_frame(dronecan.transport.Frame(fid, data)) or done
    t = dronecan.transport.Transfer()
    t.from_frames(done)
    return t


def bits(v) -> int:
    """The raw bits of a pydronecan primitive field."""
    return int(v._bits, 2)


def f32(x: float) -> int:
    return struct.unpack("<I", struct.pack("<f", x))[0]


def same_float(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or f32(a) == f32(b)


FLOATS = st.one_of(st.floats(width=32), st.floats(), st.floats(-4.0, 4.0),
                   st.sampled_from([0.0, -0.0, 0.5236, -0.5236, math.pi, -math.pi, math.nan,
                                    math.inf, -math.inf, 65504.0, 65520.0, 70000.0, 1e-6,
                                    6e-8, 3e-8]))
HEADER = st.tuples(st.integers(0, 31), st.integers(1, 127), st.integers(0, 31))
CMD = st.tuples(st.integers(0, 255), st.integers(0, 255), FLOATS)
SETTINGS = settings(max_examples=300, deadline=None, derandomize=True, database=None)


@SETTINGS
@given(hdr=HEADER, cmds=st.lists(CMD, min_size=1, max_size=15))
def test_array_command_as_pydronecan(lib, hdr, cmds) -> None:
    prio, src, tid = hdr
    C = dronecan.uavcan.equipment.actuator.Command
    m = dronecan.uavcan.equipment.actuator.ArrayCommand(
        commands=[C(actuator_id=a, command_type=t, command_value=v) for a, t, v in cmds])
    want = py_frames(m, prio, src, tid)
    c = ArrayCommand(n=len(cmds))
    for i, (a, t, v) in enumerate(cmds):
        raw = lib.dc_f16_from_f32_saturated(v)
        assert raw == bits(m.commands[i]._fields["command_value"]), v
        c.commands[i] = Command(a, t, raw)
    assert c_frames(lib, "array_command", c, prio, src, tid) == want
    res, out = c_receive(lib, want)
    assert res == [0] * (len(want) - 1) + [1]
    back = py_receive(want)
    assert (out.data_type_id, out.priority, out.source_node_id, out.transfer_id) == (
        AC, prio, src, tid)
    got = out.msg.array_command
    assert got.n == len(back.payload.commands)
    for i, pc in enumerate(back.payload.commands):
        cc = got.commands[i]
        assert (cc.actuator_id, cc.command_type) == (pc.actuator_id, pc.command_type)
        assert cc.command_value_f16 == bits(pc._fields["command_value"])
        assert same_float(lib.dc_f32_from_f16(cc.command_value_f16), pc.command_value)


@SETTINGS
@given(hdr=HEADER, aid=st.integers(0, 255), vals=st.tuples(FLOATS, FLOATS, FLOATS),
       pwr=st.integers(0, 127))
def test_actuator_status_as_pydronecan(lib, hdr, aid, vals, pwr) -> None:
    prio, src, tid = hdr
    m = dronecan.uavcan.equipment.actuator.Status(actuator_id=aid, position=vals[0],
                                                  force=vals[1], speed=vals[2],
                                                  power_rating_pct=pwr)
    want = py_frames(m, prio, src, tid)
    assert len(want) == 2
    raw = [lib.dc_f16_from_f32_saturated(v) for v in vals]
    assert raw == [bits(m._fields[k]) for k in ("position", "force", "speed")]
    c = ActuatorStatus(aid, raw[0], raw[1], raw[2], pwr)
    assert c_frames(lib, "actuator_status", c, prio, src, tid) == want
    res, out = c_receive(lib, want)
    assert res == [0, 1]
    back = py_receive(want).payload
    s = out.msg.actuator_status
    assert (out.data_type_id, out.priority, out.source_node_id, out.transfer_id) == (
        STATUS, prio, src, tid)
    assert (s.actuator_id, s.power_rating_pct) == (back.actuator_id, back.power_rating_pct)
    for k in ("position", "force", "speed"):
        assert getattr(s, f"{k}_f16") == bits(back._fields[k])
        assert same_float(lib.dc_f32_from_f16(getattr(s, f"{k}_f16")), getattr(back, k))
    # one corrupted byte anywhere in the first frame's CRC or payload: refused
    fid, d1 = want[0]
    for i in range(7):
        bad = bytes(b ^ (0x01 if j == i else 0) for j, b in enumerate(d1))
        r, _ = c_receive(lib, [(fid, bad), want[1]])
        assert r == [0, E["DC_BAD_CRC"]], i


@SETTINGS
@given(hdr=HEADER, up=st.integers(0, 2**32 - 1), health=st.integers(0, 3),
       mode=st.integers(0, 7), sub=st.integers(0, 7), vendor=st.integers(0, 0xFFFF))
def test_node_status_as_pydronecan(lib, hdr, up, health, mode, sub, vendor) -> None:
    prio, src, tid = hdr
    m = dronecan.uavcan.protocol.NodeStatus(uptime_sec=up, health=health, mode=mode,
                                            sub_mode=sub, vendor_specific_status_code=vendor)
    want = py_frames(m, prio, src, tid)
    assert len(want) == 1 and len(want[0][1]) == 8
    c = NodeStatus(up, health, mode, sub, vendor)
    assert c_frames(lib, "node_status", c, prio, src, tid) == want
    res, out = c_receive(lib, want)
    assert res == [1]
    n = out.msg.node_status
    back = py_receive(want).payload
    assert (n.uptime_sec, n.health, n.mode, n.sub_mode, n.vendor_specific_status_code) == (
        back.uptime_sec, back.health, back.mode, back.sub_mode,
        back.vendor_specific_status_code)


@SETTINGS
@given(x=st.floats(width=32))
def test_f16_conversion_is_pydronecans(lib, x) -> None:
    assert lib.dc_f16_from_f32(x) == dronecan.transport.f16_from_f32(x)
    h = lib.dc_f16_from_f32(x)
    assert same_float(lib.dc_f32_from_f16(h), dronecan.transport.f32_from_f16(h))


def c_key(out: Transfer) -> tuple:
    """A C transfer as comparable values (float16 as bits)."""
    head = (out.data_type_id, out.priority, out.source_node_id, out.transfer_id)
    if out.data_type_id == AC:
        a = out.msg.array_command
        return head + tuple((c.actuator_id, c.command_type, c.command_value_f16)
                            for c in a.commands[: a.n])
    if out.data_type_id == STATUS:
        s = out.msg.actuator_status
        return head + (s.actuator_id, s.position_f16, s.force_f16, s.speed_f16,
                       s.power_rating_pct)
    n = out.msg.node_status
    return head + (n.uptime_sec, n.health, n.mode, n.sub_mode, n.vendor_specific_status_code)


def py_key(t) -> tuple:
    p = t.payload
    head = (t.data_type_id, t.transfer_priority, t.source_node_id, t.transfer_id)
    if t.data_type_id == AC:
        return head + tuple((c.actuator_id, c.command_type, bits(c._fields["command_value"]))
                            for c in p.commands)
    if t.data_type_id == STATUS:
        return head + (p.actuator_id, bits(p._fields["position"]), bits(p._fields["force"]),
                       bits(p._fields["speed"]), p.power_rating_pct)
    return head + (p.uptime_sec, p.health, p.mode, p.sub_mode, p.vendor_specific_status_code)


def c_completed(lib, frames) -> list[tuple]:
    rx = ctypes.create_string_buffer(RX_BYTES)
    lib.dc_rx_init(rx)
    got = []
    for fid, data in frames:
        out = Transfer()
        arr = (u8 * 8).from_buffer_copy(data.ljust(8, b"\0"))
        r = lib.dc_rx_frame(rx, fid, 1, arr, len(data), ctypes.byref(out))
        assert r in (0, 1) or -r in [e.code for e in SHARED.errors.values()], r
        if r == 1:
            got.append(c_key(out))
    return got


def py_completed(frames) -> list[tuple]:
    tm = dronecan.transport.TransferManager()
    got = []
    for fid, data in frames:
        done = tm.receive_frame(dronecan.transport.Frame(fid, data))
        if done is None:
            continue
        t = dronecan.transport.Transfer()
        try:
            t.from_frames(done)
        except Exception:  # noqa: BLE001 - TransferError, ValueError (too few bits), ...
            continue
        got.append(py_key(t))
    return got


MUTATION = st.tuples(st.sampled_from(["drop", "dup", "swap", "data", "tail"]),
                     st.integers(0, 63), st.integers(0, 63))


@SETTINGS
@given(n_cmds=st.integers(1, 15), order=st.lists(st.integers(0, 2), min_size=16, max_size=16),
       mutations=st.lists(MUTATION, max_size=4), tids=st.tuples(*[st.integers(0, 31)] * 3))
def test_receiver_takes_what_pydronecan_takes(lib, n_cmds, order, mutations, tids) -> None:
    """Three transfers (an ArrayCommand of 1..15 commands, a Status, a NodeStatus) interleaved,
    then frames dropped, repeated, swapped, a data bit or a tail flag (SOT, EOT, toggle) flipped:
    the C receiver completes exactly the transfers pydronecan's TransferManager + from_frames
    completes, with the same fields (the mutations keep the frames full-length and keep each
    type's transfer id: where the C receiver is deliberately stricter, README)."""
    C = dronecan.uavcan.equipment.actuator.Command
    msgs = [
        (dronecan.uavcan.equipment.actuator.ArrayCommand(
            commands=[C(actuator_id=i + 1, command_type=1, command_value=0.1 * i)
                      for i in range(n_cmds)]), 1, 10, tids[0]),
        (dronecan.uavcan.equipment.actuator.Status(actuator_id=1, position=0.25, force=0.0,
                                                   speed=-1.5, power_rating_pct=127),
         16, 20, tids[1]),
        (dronecan.uavcan.protocol.NodeStatus(uptime_sec=77, health=1, mode=0, sub_mode=0,
                                             vendor_specific_status_code=0x0101), 20, 20,
         tids[2]),
    ]
    queues = [py_frames(*m) for m in msgs]
    frames = []
    for k in order + [0, 1, 2] * 9:  # interleave, then the rest in turn
        if queues[k]:
            frames.append(queues[k].pop(0))
    assert not any(queues)
    for kind, i, j in mutations:
        i %= len(frames)
        fid, data = frames[i]
        if kind == "drop" and len(frames) > 1:
            del frames[i]
        elif kind == "dup":
            frames.insert(i, frames[i])
        elif kind == "swap" and i + 1 < len(frames):
            frames[i], frames[i + 1] = frames[i + 1], frames[i]
        elif kind == "data" and len(data) > 1:
            b = bytearray(data)
            b[j % (len(data) - 1)] ^= 1 << (j % 8)
            frames[i] = (fid, bytes(b))
        elif kind == "tail":
            frames[i] = (fid, data[:-1] + bytes([data[-1] ^ (0x20, 0x40, 0x80)[j % 3]]))
    assert c_completed(lib, frames) == py_completed(frames)


# ---- Cortex-M4F -----------------------------------------------------------------------------
def _arm(tool: str, *args: str) -> str:
    r = subprocess.run([tool, *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_cortex_m4f_dronecan_codec_has_no_floating_point() -> None:
    """The codec object references no float or double routine and has no VFP instruction; the
    float16 conversion no soft-double (its float multiply is the FPU's); neither object is in the
    size images of make m4-report."""
    needs_tool("arm-none-eabi-gcc", "arm-none-eabi-gcc (gcc-arm-none-eabi) is not installed")
    needs_tool("arm-none-eabi-nm", "arm-none-eabi-nm (binutils-arm-none-eabi) is not installed")
    needs_tool("arm-none-eabi-objdump", "arm-none-eabi-objdump is not installed")
    out = make("m4-dronecan")
    print(out[-1500:])
    codec = FW / "build" / "m4" / "dronecan_codec.o"
    f16 = FW / "build" / "m4" / "dronecan_f16.o"
    und = _arm("arm-none-eabi-nm", "-u", str(codec)).split()
    assert not [s for s in und if s.startswith("__aeabi")], und
    assert set(und[1::2]) <= {"memcpy", "memset"}, und
    assert "dc_rx_frame" in _arm("arm-none-eabi-nm", str(codec))
    dis = _arm("arm-none-eabi-objdump", "-d", str(codec))
    assert not re.search(r"\sv(add|sub|mul|div|mov|cvt|cmp|ldr|str|neg|abs|sqrt)", dis)
    assert "__aeabi_d" not in _arm("arm-none-eabi-nm", "-u", str(f16))
    assert re.search(r"\svmul\.f32", _arm("arm-none-eabi-objdump", "-d", str(f16)))
    # the integer codec's sources name no floating point type
    for p in (FW / "src" / "dronecan_codec.c", FW / "include" / "dronecan_codec.h"):
        code = re.sub(r"/\*.*?\*/", "", p.read_text(), flags=re.S)
        assert not re.search(r"\b(float|double|long double)\b", code), p
    # and the size images are linked without it
    dry = make("-n", "m4-report")
    assert "dronecan" not in "\n".join(ln for ln in dry.splitlines() if ".elf" in ln)
