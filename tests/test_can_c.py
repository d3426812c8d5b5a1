"""The C codec of the fin-servo protocol (firmware_c/src/servo_codec.c) against the committed
reference frames (tests/vectors/can_frames.txt, made by tools/gen_can_vectors.py with cantools),
byte for byte, through ctypes; and the committed frames are those the DBC gives today."""

from __future__ import annotations

import ctypes
import importlib.util
import math
import pathlib
import shutil
import subprocess

import pytest

from autopilot.params import SHARED
from autopilot.runtime import servo_codec as sc

ROOT = pathlib.Path(__file__).resolve().parents[1]
VECTORS = ROOT / "tests" / "vectors" / "can_frames.txt"
C_SRC = ROOT / "firmware_c" / "src" / "servo_codec.c"
C_INC = ROOT / "firmware_c" / "include"
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion",
          "-Wsign-conversion", "-Wshadow"]

#: What the C codec returns for each refusal: -code, the codes of autopilot/data/shared.toml.
E_RANGE = -SHARED.errors["OUT_OF_RANGE"].code
E_NONFINITE = -SHARED.errors["NONFINITE"].code
REASON_CODE = {reason: -code for reason, code in sc.REASON_CODES.items()}


class Cmd(ctypes.Structure):
    _fields_ = [("angle_deg", ctypes.c_double), ("enable", ctypes.c_uint8),
                ("lockstep", ctypes.c_uint8), ("counter", ctypes.c_uint8),
                ("step", ctypes.c_uint32)]


class Status(ctypes.Structure):
    _fields_ = [("meas_deg", ctypes.c_double), ("tracked_deg", ctypes.c_double),
                ("state", ctypes.c_uint8), ("faults", ctypes.c_uint8),
                ("counter", ctypes.c_uint8), ("step_lsb", ctypes.c_uint8)]


class Heartbeat(ctypes.Structure):
    _fields_ = [("uptime_s", ctypes.c_uint16), ("current_a", ctypes.c_double),
                ("temperature_c", ctypes.c_int8), ("voltage_v", ctypes.c_double),
                ("fw_version", ctypes.c_uint8), ("counter", ctypes.c_uint8)]


class Counter4(ctypes.Structure):
    _fields_ = [("valid", ctypes.c_uint8), ("last", ctypes.c_uint8),
                ("stale_run", ctypes.c_uint8), ("lost", ctypes.c_uint32)]


FRAMES = {"FIN_CMD": (Cmd, "cmd", sc.CMD_ID), "FIN_STATUS": (Status, "status", sc.STATUS_ID),
          "FIN_HEARTBEAT": (Heartbeat, "heartbeat", sc.HEARTBEAT_ID)}
BY_ID = {v[2]: (v[0], v[1]) for v in FRAMES.values()}


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler (gcc) on this machine")
    out = tmp_path_factory.mktemp("servo_codec") / "libservo_codec.so"
    r = subprocess.run([cc, *CFLAGS, "-fPIC", "-shared", f"-I{C_INC}", str(C_SRC), "-o",
                        str(out), "-lm"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr  # warnings are errors: the file must be clean
    return ctypes.CDLL(str(out))


def parse(line: str):
    kind, *rest = line.split()
    if kind == "reject":
        fid = int(rest[0], 16)
        kv = dict(t.split("=", 1) for t in rest[1:])
        return kind, fid, kv
    kv = dict(t.split("=", 1) for t in rest[1:])
    return kind, rest[0], kv


def vectors():
    return [parse(ln) for ln in VECTORS.read_text().splitlines() if ln and ln[0] != "#"]


def fill(struct_cls, kv):
    s = struct_cls()
    for name, ctype in struct_cls._fields_:
        v = kv[name]
        setattr(s, name, float(v) if ctype is ctypes.c_double else int(v))
    return s


def test_vectors_are_up_to_date() -> None:
    spec = importlib.util.spec_from_file_location("gen_can_vectors",
                                                  ROOT / "tools" / "gen_can_vectors.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert VECTORS.read_text() == mod.generate(), "run tools/gen_can_vectors.py"


def test_python_codec_matches_vectors() -> None:
    n = 0
    for kind, what, kv in vectors():
        if kind == "reject":
            dec = sc.Decoder(accept=(sc.CMD_ID, sc.STATUS_ID, sc.HEARTBEAT_ID))
            msg = type("F", (), {"arbitration_id": what, "data": bytes.fromhex(kv["data"]),
                                 "is_extended_id": kv["ext"] == "1"})()
            assert dec.decode(msg) is None and dec.last_reason == kv["reason"], (what, kv)
            n += 1
    assert n > 10


def test_c_codec_encodes_every_frame_byte_for_byte(lib) -> None:
    buf = (ctypes.c_uint8 * 8)()
    checked = {"encode": 0, "refuse": 0}
    for kind, what, kv in vectors():
        if kind == "reject":
            continue
        struct_cls, fn, _ = FRAMES[what]
        s = fill(struct_cls, {k: v for k, v in kv.items() if k != "data"}) \
            if all(k in kv for k, _ in struct_cls._fields_) else None
        if kind == "refuse" and s is not None:
            # values a C struct cannot hold (counter 16 in uint8 is fine; 2**32 step is not)
            if what == "FIN_CMD" and int(kv["step"]) >= 2**32:
                continue
        r = getattr(lib, f"servo_encode_{fn}")(ctypes.byref(s), buf)
        if kind == "encode":
            assert r == 0, (what, kv)
            assert bytes(buf).hex().upper() == kv["data"], (what, kv)
        else:
            assert r in (E_RANGE, E_NONFINITE), (what, kv, r)
            if any(v in ("nan", "inf", "-inf") for v in kv.values()):
                assert r == E_NONFINITE
        checked[kind] += 1
    assert checked["encode"] >= 25 and checked["refuse"] >= 15


def test_c_codec_decodes_and_rejects(lib) -> None:
    for kind, what, kv in vectors():
        if kind == "encode":
            struct_cls, fn, fid = FRAMES[what]
            data = bytes.fromhex(kv["data"])
            out = struct_cls()
            arr = (ctypes.c_uint8 * 8).from_buffer_copy(data)
            assert getattr(lib, f"servo_decode_{fn}")(fid, 0, arr, 8, ctypes.byref(out)) == 0
            py = sc.Decoder(accept=[fid], check_counter=False).decode(
                type("F", (), {"arbitration_id": fid, "data": data})())
            for name, ctype in struct_cls._fields_:
                cv = getattr(out, name)
                pv = getattr(py, name)
                if name == "faults":
                    pv = int(kv["faults"]) | (0x80 if int(kv["faults"]) & 0x0F else 0)
                if ctype is ctypes.c_double:
                    assert math.isclose(cv, pv, abs_tol=1e-9), (what, name, cv, pv)
                    assert abs(cv - float(kv[name])) <= 0.005 + 1e-9 or "current" in name \
                        or "voltage" in name
                else:
                    assert cv == int(pv), (what, name)
        elif kind == "reject":
            data = bytes.fromhex(kv["data"])
            arr = (ctypes.c_uint8 * max(1, len(data))).from_buffer_copy(data or b"\0")
            struct_cls, fn = BY_ID.get(what, (Cmd, "cmd"))
            out = struct_cls()
            r = getattr(lib, f"servo_decode_{fn}")(what, int(kv["ext"]), arr, len(data),
                                                    ctypes.byref(out))
            assert r == REASON_CODE[kv["reason"]], (hex(what), kv, r)


def test_c_counter_matches_python(lib) -> None:
    seq = [5, 5, 6, 4, 9, 9, 10, 11, 12, 13, 14, 15, 0, 1, 10, 11, 12, 13, 14, 2, 2]
    t = Counter4()
    lib.servo_counter_reset(ctypes.byref(t))
    py = sc.CounterTracker()
    for c in seq:
        verdict = py.check(c)
        want = 0 if verdict == "ok" else REASON_CODE[verdict]
        assert lib.servo_counter_check(ctypes.byref(t), ctypes.c_uint8(c)) == want, c
    assert t.lost == py.lost


def test_c_crc(lib) -> None:
    lib.servo_crc8.restype = ctypes.c_uint8
    data = (ctypes.c_uint8 * 9).from_buffer_copy(b"123456789")
    assert lib.servo_crc8(data, ctypes.c_size_t(9)) == 0x4B
