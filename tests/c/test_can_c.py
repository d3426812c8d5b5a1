"""The C codec of the fin-servo protocol (firmware_c/src/servo_codec.c, integer API in the DBC's
raw units) and its unit conversion (servo_units.c, outside the codec) against the committed
reference frames (tests/vectors/can_frames.txt, made by tools/gen_can_vectors.py with cantools),
byte for byte, through ctypes; and the committed frames are those the DBC gives today.

The vectors give physical values; the C side converts them with servo_units (the double build:
the same raw values as cantools) and encodes the raw values. Refusals carry the error codes of
autopilot/data/shared.toml (-code)."""

from __future__ import annotations

import ctypes
import importlib.util
import math
import pathlib
import random
import shutil
import subprocess

import pytest

from autopilot.ccore import ServoCmd, ServoCounter, ServoHeartbeat, ServoStatus
from autopilot.params import SHARED
from autopilot.runtime import servo_codec as sc

ROOT = pathlib.Path(__file__).resolve().parents[2]
VECTORS = ROOT / "tests" / "vectors" / "can_frames.txt"
FW = ROOT / "firmware_c"
C_SRCS = [FW / "src" / "servo_codec.c", FW / "src" / "servo_units.c"]
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion",
          "-Wsign-conversion", "-Wshadow", "-Wdouble-promotion", "-Wfloat-equal"]

#: What the C codec returns for each refusal: -code, the codes of autopilot/data/shared.toml.
E_RANGE = -SHARED.errors["OUT_OF_RANGE"].code
E_NONFINITE = -SHARED.errors["NONFINITE"].code
E_ARG = -SHARED.errors["ARG"].code
REASON_CODE = {reason: -code for reason, code in sc.REASON_CODES.items()}

FRAMES = {"FIN_CMD": (ServoCmd, "cmd", sc.CMD_ID),
          "FIN_STATUS": (ServoStatus, "status", sc.STATUS_ID),
          "FIN_HEARTBEAT": (ServoHeartbeat, "heartbeat", sc.HEARTBEAT_ID)}
BY_ID = {v[2]: (v[0], v[1]) for v in FRAMES.values()}
#: physical field of the vectors -> (raw struct field, servo_units quantity)
PHYSICAL = {"angle_deg": ("angle_cdeg", "angle"), "meas_deg": ("meas_cdeg", "angle"),
            "tracked_deg": ("tracked_cdeg", "angle"), "current_a": ("current_raw", "current"),
            "voltage_v": ("voltage_raw", "voltage")}
RAW_T = {"angle": ctypes.c_int16, "current": ctypes.c_uint8, "voltage": ctypes.c_uint8}


def _declare(lib: ctypes.CDLL, real_t) -> ctypes.CDLL:
    i8, P = ctypes.c_int8, ctypes.POINTER
    for fn in ("cmd", "status", "heartbeat"):
        getattr(lib, f"servo_encode_{fn}").restype = i8
        d = getattr(lib, f"servo_decode_{fn}")
        d.restype = i8
        d.argtypes = [ctypes.c_uint32, ctypes.c_int, P(ctypes.c_uint8), ctypes.c_size_t,
                      ctypes.c_void_p]
    lib.servo_counter_check.restype = i8
    lib.servo_counter_check.argtypes = [P(ServoCounter), ctypes.c_uint8]
    lib.servo_crc8.restype = ctypes.c_uint8
    for q, raw_t in RAW_T.items():
        to = getattr(lib, f"servo_units_{q}_to_raw")
        to.restype, to.argtypes = i8, [real_t, P(raw_t)]
        back = getattr(lib, f"servo_units_{q}_from_raw")
        back.restype, back.argtypes = real_t, [raw_t]
    lib.servo_units_rad_to_raw.restype = i8
    lib.servo_units_rad_to_raw.argtypes = [real_t, P(ctypes.c_int16)]
    lib.servo_units_rad_from_raw.restype = real_t
    lib.servo_units_rad_from_raw.argtypes = [ctypes.c_int16]
    return lib


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler (gcc) on this machine")
    out = tmp_path_factory.mktemp("servo_codec") / "libservo_codec.so"
    r = subprocess.run([cc, *CFLAGS, "-fPIC", "-shared", f"-I{FW / 'include'}",
                        f"-I{FW / 'src'}", *map(str, C_SRCS), "-o", str(out), "-lm"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr  # warnings are errors: the files must be clean
    return _declare(ctypes.CDLL(str(out)), ctypes.c_double)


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


def to_raw(lib, q: str, value: float) -> tuple[int, int | None]:
    """(result, raw) of servo_units_<q>_to_raw."""
    raw = RAW_T[q]()
    r = getattr(lib, f"servo_units_{q}_to_raw")(value, ctypes.byref(raw))
    return r, (raw.value if r == 0 else None)


def fill(lib, struct_cls, kv) -> tuple[ctypes.Structure, int]:
    """The raw struct of a vector's physical fields (through servo_units) and the first
    conversion error (0 if none)."""
    s = struct_cls()
    err = 0
    for name, v in kv.items():
        if name in PHYSICAL:
            field, q = PHYSICAL[name]
            r, raw = to_raw(lib, q, float(v))
            if r != 0:
                err = err or r
                continue
            setattr(s, field, raw)
        elif name != "data":
            setattr(s, name, int(v))
    return s, err


def py_angle_raw(deg: float) -> int:
    """The raw CMD_ANGLE cantools encodes for deg."""
    return int.from_bytes(sc.encode_command(sc.Command(deg))[:2], "little", signed=True)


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
        if what == "FIN_CMD" and int(kv["step"]) >= 2**32:
            continue  # a value the uint32 field cannot hold
        s, err = fill(lib, struct_cls, kv)
        r = err or getattr(lib, f"servo_encode_{fn}")(ctypes.byref(s), buf)
        if kind == "encode":
            assert r == 0, (what, kv)
            assert bytes(buf).hex().upper() == kv["data"], (what, kv)
        else:
            assert r in (E_RANGE, E_NONFINITE), (what, kv, r)
            assert (r == E_NONFINITE) == any(v in ("nan", "inf", "-inf") for v in kv.values())
        checked[kind] += 1
    assert checked["encode"] >= 25 and checked["refuse"] >= 15


def test_c_codec_takes_raw_units(lib) -> None:
    """The integer API: raw angles are range-checked (+-18000 = +-180 deg), the encoder writes
    them as they are, and the structs hold no floating point."""
    buf = (ctypes.c_uint8 * 8)()
    for raw, want in ((18000, 0), (-18000, 0), (18001, E_RANGE), (-18001, E_RANGE),
                      (32767, E_RANGE), (-32768, E_RANGE), (1234, 0)):
        cmd = ServoCmd(angle_cdeg=raw, enable=1)
        assert lib.servo_encode_cmd(ctypes.byref(cmd), buf) == want, raw
        if want == 0:
            assert int.from_bytes(bytes(buf[:2]), "little", signed=True) == raw
            assert bytes(buf) == sc.encode_command(sc.Command(raw / 100))
    hb = ServoHeartbeat(current_raw=255, voltage_raw=255, temperature_c=125, counter=15)
    assert lib.servo_encode_heartbeat(ctypes.byref(hb), buf) == 0
    assert bytes(buf) == sc.encode_heartbeat(sc.Heartbeat(0, 12.75, 125, 25.5, 0, 15))
    for cls in (ServoCmd, ServoStatus, ServoHeartbeat, ServoCounter):
        for _, t in cls._fields_:
            assert t not in (ctypes.c_double, ctypes.c_float), cls
    assert lib.servo_encode_cmd(None, buf) == E_ARG
    assert lib.servo_decode_cmd(sc.CMD_ID, 0, buf, 8, None) == E_ARG
    assert lib.servo_counter_check(None, 0) == E_ARG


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
            for name, v in kv.items():
                if name == "data":
                    continue
                pv = getattr(py, name)
                if name in PHYSICAL:
                    field, q = PHYSICAL[name]
                    raw = getattr(out, field)
                    cv = getattr(lib, f"servo_units_{q}_from_raw")(raw)
                    assert cv == pv, (what, name, raw, cv, pv)  # the same double
                    _, want_raw = to_raw(lib, q, float(v))
                    assert raw == want_raw, (what, name)
                else:
                    cv = getattr(out, name)
                    if name == "faults":
                        pv = int(v) | (0x80 if int(v) & 0x0F else 0)
                    assert cv == int(pv), (what, name)
        elif kind == "reject":
            data = bytes.fromhex(kv["data"])
            arr = (ctypes.c_uint8 * max(1, len(data))).from_buffer_copy(data or b"\0")
            struct_cls, fn = BY_ID.get(what, (ServoCmd, "cmd"))
            out = struct_cls()
            r = getattr(lib, f"servo_decode_{fn}")(what, int(kv["ext"]), arr, len(data),
                                                    ctypes.byref(out))
            assert r == REASON_CODE[kv["reason"]], (hex(what), kv, r)
            assert bytes(out) == bytes(len(bytes(out))), "out written on a refusal"


def test_units_round_as_cantools(lib) -> None:
    """servo_units (double) gives the raw value cantools encodes: ties to even on the 0.01 deg
    grid, the edges, and random angles; math.degrees for the fin command in rad; the
    Python decoder's values back."""
    rng = random.Random(7)
    degs = [k * 0.005 for k in range(-36000, 36001, 37)] + [179.995, -179.995, 180.0, -180.0,
                                                          0.015, 0.025, -0.005, 1e-300, -0.0]
    degs += [rng.uniform(-180.0, 180.0) for _ in range(3000)]
    for d in degs:
        r, raw = to_raw(lib, "angle", d)
        assert r == 0 and raw == py_angle_raw(d), d
        assert lib.servo_units_angle_from_raw(raw) == round(raw * 0.01, 2)
    for _ in range(3000):
        rad = rng.uniform(-math.pi, math.pi)
        raw = ctypes.c_int16()
        assert lib.servo_units_rad_to_raw(rad, ctypes.byref(raw)) == 0
        assert raw.value == py_angle_raw(math.degrees(rad)), rad
        assert lib.servo_units_rad_from_raw(raw.value) == math.radians(round(raw.value * 0.01, 2))
    for a in [k * 0.025 for k in range(0, 511)]:
        r, raw = to_raw(lib, "current", a)
        want = sc.encode_heartbeat(sc.Heartbeat(0, a, 20, 24.0, 1, 0))[2]
        assert r == 0 and raw == want, a
    for v in [k * 0.05 for k in range(0, 511)]:
        r, raw = to_raw(lib, "voltage", v)
        want = sc.encode_heartbeat(sc.Heartbeat(0, 1.0, 20, v, 1, 0))[4]
        assert r == 0 and raw == want, v
    for q, bad in (("angle", 180.01), ("angle", -1e300), ("current", -0.01), ("current", 12.76),
                   ("voltage", 25.51)):
        assert to_raw(lib, q, bad)[0] == E_RANGE, (q, bad)
    for q in RAW_T:
        for bad in (math.nan, math.inf, -math.inf):
            assert to_raw(lib, q, bad)[0] == E_NONFINITE, (q, bad)


def test_float_units_within_one_lsb() -> None:
    """The float build of servo_units (what the Cortex-M4F runs): within one raw LSB of
    cantools (float32 rounding near a rounding boundary), the same refusals."""
    if shutil.which("make") is None:
        pytest.skip("no make: the C library cannot be built")
    from autopilot import ccore

    flib = _declare(ccore.load("float").lib, ctypes.c_float)
    rng = random.Random(11)
    worst = 0
    for _ in range(5000):
        d = rng.uniform(-180.0, 180.0)
        r, raw = to_raw(flib, "angle", d)
        assert r == 0
        worst = max(worst, abs(raw - py_angle_raw(d)))
    assert worst <= 1
    assert to_raw(flib, "angle", math.nan)[0] == E_NONFINITE
    assert to_raw(flib, "angle", 181.0)[0] == E_RANGE
    assert to_raw(flib, "current", 12.75) == (0, 255)


def test_c_counter_matches_python(lib) -> None:
    seq = [5, 5, 6, 4, 9, 9, 10, 11, 12, 13, 14, 15, 0, 1, 10, 11, 12, 13, 14, 2, 2]
    t = ServoCounter()
    lib.servo_counter_reset(ctypes.byref(t))
    py = sc.CounterTracker()
    for c in seq:
        verdict = py.check(c)
        want = 0 if verdict == "ok" else REASON_CODE[verdict]
        assert lib.servo_counter_check(ctypes.byref(t), c) == want, c
    assert t.lost == py.lost


def test_c_crc(lib) -> None:
    data = (ctypes.c_uint8 * 9).from_buffer_copy(b"123456789")
    assert lib.servo_crc8(data, ctypes.c_size_t(9)) == 0x4B
