"""autopilot/mission_files.py: QGC WPL 110 as MAVProxy reads and writes it (pymavlink's
MAVWPLoader the reference), QGroundControl .plan files, the fixtures in tests/data/ and
tools/plan_to_wpl.py."""

from __future__ import annotations

import copy
import importlib.util
import json
import math
import os
import pathlib
import subprocess
import sys
from typing import Any

import pytest

from autopilot.mission import MAV_MISSION_ACCEPTED, SUPPORTED_COMMANDS, MissionItem, check_item
from autopilot.mission_files import (
    COMPLEX_ITEM_TYPES,
    LOCATION_COMMANDS,
    MAX_ITEMS,
    Item,
    MissionFileError,
    command_name,
    drop_unsupported,
    positioned,
    read_qgc_plan,
    read_wpl,
    write_wpl,
)

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
TOOL = ROOT / "tools" / "plan_to_wpl.py"
HDR = "QGC WPL 110\n"
HOME = "0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t59.000000\t10.500000\t0.000000\t1\n"

_spec = importlib.util.spec_from_file_location("plan_to_wpl", TOOL)
plan_to_wpl = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(plan_to_wpl)


def _mavwp():
    from pymavlink import mavutil, mavwp

    # MAVWPLoader builds its items with mavutil's dialect module, MAVLink 2's when MAVLINK20 is
    # set. Make the two agree: a module imported earlier in this process (tools/plot_tlog.py)
    # may have set MAVLINK20 after mavutil chose MAVLink 1 (a fresh CI run's order did)
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect(mavutil.current_dialect)
    return mavutil.mavlink, mavwp


def _loader_items(path: pathlib.Path) -> list[Any]:
    _, mavwp = _mavwp()
    wl = mavwp.MAVWPLoader()
    wl.load(str(path))
    return [wl.wp(i) for i in range(wl.count())]


def _same_as_loader(items: list[Item], loaded: list[Any], tol: int = 0) -> None:
    """Our items and MAVWPLoader's (float degrees) are the same mission (positions within
    ``tol`` degE7)."""
    assert len(items) == len(loaded)
    for it, w in zip(items, loaded, strict=True):
        assert (it.seq, it.frame, it.command, it.current, it.autocontinue) == \
            (w.seq, w.frame, w.command, w.current, w.autocontinue)
        ours = (it.param1, it.param2, it.param3, it.param4, it.z)
        theirs = (w.param1, w.param2, w.param3, w.param4, w.z)
        assert all(a == b or (math.isnan(a) and math.isnan(b))  # NaN: "unset", both ways
                   for a, b in zip(ours, theirs, strict=True)), (ours, theirs)
        if positioned(it.frame, it.command):
            assert abs(it.x - round(w.x * 1e7)) <= tol and abs(it.y - round(w.y * 1e7)) <= tol
        else:
            assert (it.x, it.y) == (w.x, w.y)


def _refused(fn, arg, where: str, what: str) -> str:
    with pytest.raises(MissionFileError) as ei:
        fn(arg)
    msg = str(ei.value)
    assert "\n" not in msg, msg
    assert msg.startswith(where), msg
    assert what in msg, msg
    return msg


# --- the tables against pymavlink ---------------------------------------------------------------

def test_location_commands_and_names_are_pymavlinks() -> None:
    from pymavlink.dialects.v20 import ardupilotmega

    enum = ardupilotmega.enums["MAV_CMD"]
    located = {k for k, v in enum.items() if getattr(v, "has_location", False)
               and not v.name.endswith("ENUM_END")}
    assert located == LOCATION_COMMANDS
    for cmd in (16, 20, 21, 177, 178, 206, 530, 2000):
        assert command_name(cmd) == enum[cmd].name
    assert command_name(54321) == "MAV_CMD 54321"
    assert issubclass(MissionFileError, ValueError)


# --- WPL: MAVProxy's files --------------------------------------------------------------------

def _mavproxy_file(tmp_path: pathlib.Path) -> pathlib.Path:
    """A file MAVWPLoader.save wrote, of varied items."""
    mavlink, mavwp = _mavwp()
    wl = mavwp.MAVWPLoader()
    rows = [  # frame, command, current, autocontinue, p1..p4, x, y, z
        (0, 16, 1, 1, 0, 0, 0, 0, 59.0, 10.5, 0.0),
        (3, 16, 0, 1, 1.5, 2.25, 0, -1, 59.0012345678, 10.4987654321, -12.5),
        (10, 16, 0, 1, 0, 2, 0, 0, 59.00089831, 10.50174012, 5.0),
        (10, 16, 0, 0, 0, 0, 0, 0, -33.8567844, -151.2152967, 123456.789),
        (2, 178, 0, 1, 1, 1.5, -1, 0, 0, 0, 0),
        (0, 203, 0, 1, 0, 0, 0, 0, 1, 0, 0),             # DIGICAM_CONTROL: x = shoot, integer
        (2, 206, 0, 1, 25.0, 0, 1, 0, 0, 0, 0),
        (0, 177, 0, 1, 2, 3, 0, 0, 0, 0, 0),
        (3, 21, 0, 1, 0, 0, 0, 0, 89.9999999, 179.9999999, 0.0),
    ]
    for fr, cmd, cur, ac, p1, p2, p3, p4, x, y, z in rows:
        wl.add(mavlink.MAVLink_mission_item_message(0, 0, 0, fr, cmd, cur, ac, p1, p2, p3, p4,
                                                    x, y, z))
    path = tmp_path / "mavproxy.waypoints"
    wl.save(str(path))
    return path


def test_wpl_round_trips_a_mavproxy_file_byte_for_byte(tmp_path: pathlib.Path) -> None:
    path = _mavproxy_file(tmp_path)
    text = path.read_text()
    items = read_wpl(text)
    assert write_wpl(items) == text
    assert read_wpl(path.read_bytes()) == items
    _same_as_loader(items, _loader_items(path))
    assert (items[1].x, items[1].y) == (590012350, 104987650)    # the file's 6 decimals
    assert items[5].x == 1 and items[4].x == 0                        # integer params
    assert all(isinstance(v, int) for it in items for v in (it.x, it.y))


def test_mavwploader_loads_what_write_wpl_writes(tmp_path: pathlib.Path) -> None:
    """The plan's degE7 positions go through the WPL's 6 decimals: within 5 degE7 (5.6 cm)."""
    items = read_qgc_plan((DATA / "survey.plan").read_text())
    path = tmp_path / "out.waypoints"
    path.write_text(write_wpl(items))
    _same_as_loader(items, _loader_items(path), tol=5)
    back = read_wpl(path.read_text())
    assert [it._replace(x=0, y=0) for it in back] == [it._replace(x=0, y=0) for it in items]
    assert max(max(abs(a.x - b.x), abs(a.y - b.y)) for a, b in zip(back, items, strict=True)) \
        <= 5
    assert write_wpl(back) == path.read_text()


_MAVPROXY_UPLOAD = r"""
import json, sys, types
from MAVProxy.modules.lib import mission_item_protocol as mip
from pymavlink import mavwp
C = mip.MissionItemProtocolModule
me = types.SimpleNamespace()
me.has_location = lambda c: C.has_location(me, c)
wl = mavwp.MAVWPLoader()
wl.load(sys.argv[1])
ms = [C.wp_to_mission_item_int(me, wl.wp(i)) for i in range(wl.count())]
print(json.dumps([[m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2,
                   m.param3, m.param4, m.x, m.y, m.z, m.mission_type] for m in ms]))
"""


def test_items_are_the_mission_item_ints_mavproxy_uploads(tmp_path: pathlib.Path) -> None:
    """``wp load`` then upload: MAVProxy converts each item with wp_to_mission_item_int (in its
    MAVLink 2 process); read_wpl's items are those messages (x, y within 1 degE7: MAVProxy
    truncates where read_wpl rounds)."""
    path = _mavproxy_file(tmp_path)
    for f in (path, DATA / "survey.waypoints"):
        r = subprocess.run([sys.executable, "-c", _MAVPROXY_UPLOAD, str(f)], capture_output=True,
                           text=True, timeout=60, env={**os.environ, "MAVLINK20": "1"})
        assert r.returncode == 0, r.stderr
        sent = [Item(*row) for row in json.loads(r.stdout)]
        ours = read_wpl(f.read_text())
        assert [it._replace(x=0, y=0) for it in sent] == [it._replace(x=0, y=0) for it in ours]
        assert all(abs(a.x - b.x) <= 1 and abs(a.y - b.y) <= 1
                   for a, b in zip(sent, ours, strict=True))
        assert [(a.x, a.y) for a in sent if not positioned(a.frame, a.command)] == \
            [(b.x, b.y) for b in ours if not positioned(b.frame, b.command)]


def test_wpl_reads_what_mavwploader_tolerates() -> None:
    body = "1\t0\t3\t16\t0\t0\t0\t0\t59.001\t10.501\t-5\t1"
    text = "\ufeff" + HDR.replace("\n", "\r\n") + "\r\n# home\r\n" + HOME.replace("\t", "  ") \
        + "\n   \n# a comment\n" + body + "\n"
    items = read_wpl(text)
    assert [it.seq for it in items] == [0, 1]
    assert items[1] == Item(1, 3, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 590010000, 105010000, -5.0, 0)
    mp_home = "0\t1\t0\t0\t0\t0\t0\t0\t59\t10.5\t0\t1\n"         # Mission Planner's home: cmd 0
    assert read_wpl(HDR + mp_home)[0].command == 16


def test_wpl_reads_and_writes_a_nan_param_as_mavwploader(tmp_path: pathlib.Path) -> None:
    """QGroundControl and MAVProxy write ``nan`` for an unused param (MAVLink's "unused /
    default": a waypoint's param4 yaw); it is read as NaN in params 1-4 and written back as
    MAVWPLoader.save writes it (``%f`` of NaN: ``nan``)."""
    mavlink, mavwp = _mavwp()
    wl = mavwp.MAVWPLoader()
    for seq, (p4, x, y, z) in enumerate([(0.0, 59.0, 10.5, 0.0),
                                         (math.nan, 59.001, 10.501, -5.0)]):
        wl.add(mavlink.MAVLink_mission_item_message(0, 0, seq, 3 if seq else 0, 16, 0, 1, 0.0,
                                                    0.0, 0.0, p4, x, y, z))
    path = tmp_path / "nan.waypoints"
    wl.save(str(path))
    text = path.read_text()
    assert text.splitlines()[2] == "1\t0\t3\t16\t0.000000\t0.000000\t0.000000\tnan\t" \
        "59.001000\t10.501000\t-5.000000\t1"
    items = read_wpl(text)
    wp = items[1]
    assert math.isnan(wp.param4) and wp._replace(param4=0.0) == \
        Item(1, 3, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 590010000, 105010000, -5.0, 0)
    assert write_wpl(items) == text                        # byte for byte, nan as MAVWPLoader
    loaded = _loader_items(path)
    assert math.isnan(loaded[1].param4)
    loaded[1].param4 = 0.0                                 # NaN != NaN: compare the rest
    _same_as_loader([it._replace(param4=0.0) for it in items], loaded)
    assert check_item(wp) == (MAV_MISSION_ACCEPTED, "")    # the flight code's NaN yaw
    for tok in ("NaN", "-nan", "+NAN"):                    # any case, sign ignored
        other = read_wpl(_wpl(HOME[:-1], _with(7, tok)))[1].param4
        assert math.isnan(other)
    assert math.isnan(read_wpl(_wpl(HOME[:-1], _with(4, "nan")))[1].param1)


def test_item_is_the_mission_item() -> None:
    assert Item is MissionItem


def test_wpl_rounds_degrees_to_the_nearest_degE7() -> None:
    line = "0\t0\t0\t16\t0\t0\t0\t0\t59.00000006\t-10.00000006\t0\t1\n"
    it = read_wpl(HDR + line)[0]
    assert (it.x, it.y) == (590000001, -100000001)      # MAVProxy's int() would give ...000
    assert int(59.00000006 * 1e7) == 590000000


def _wpl(*lines: str) -> str:
    return HDR + "".join(line + "\n" for line in lines)


_WP = "1\t0\t3\t16\t0\t0\t0\t0\t59.001\t10.501\t5\t1"


def _with(field: int, value: str, line: str = _WP) -> str:
    a = line.split("\t")
    a[field] = value
    return "\t".join(a)


WPL_REFUSALS = [
    ("", "line 1:", "empty file"),
    ("  \n\n", "line 1:", "empty file"),
    ("QGC WPL 100\n" + HOME, "line 1:", "unsupported format"),
    ("QGC WPL 120\n" + HOME, "line 1:", "unsupported format"),
    ("QGC WPL PB 110\n", "line 1:", "unsupported format"),
    ("waypoints\n" + HOME, "line 1:", "not a QGC WPL file"),
    (HOME, "line 1:", "not a QGC WPL file"),
    (HDR, "line 1:", "no mission items"),
    (HDR + "# only a comment\n", "line 1:", "no mission items"),
    (_wpl(HOME[:-1], "1\t0\t3\t16\t0\t0\t0\t0\t59\t10.5\t5"), "line 3:", "11 fields"),
    (_wpl(HOME[:-1], _WP + "\t7"), "line 3:", "13 fields"),
    (_wpl(HOME[:-1], _with(4, "abc")), "line 3:", "param1 'abc' is not a number"),
    (_wpl(HOME[:-1], _with(4, "1_0")), "line 3:", "is not a number"),
    (_wpl(HOME[:-1], _with(0, "1.0")), "line 3:", "seq '1.0' is not an integer"),
    (_wpl(HOME[:-1], _with(3, "x16")), "line 3:", "command 'x16' is not an integer"),
    (_wpl(HOME[:-1], _with(7, "inf")), "line 3:", "param4 is inf: not finite"),
    (_wpl(HOME[:-1], _with(4, "-Infinity")), "line 3:", "param1 is -Infinity: not finite"),
    (_wpl(HOME[:-1], _with(10, "nan")), "line 3:", "z (altitude) is nan: not finite"),
    (_wpl(HOME[:-1], _with(9, "-nan")), "line 3:", "y (longitude) is -nan: not finite"),
    (_wpl(HOME[:-1], _with(7, "nan(1)")), "line 3:", "param4 'nan(1)' is not a number"),
    (_wpl(HOME[:-1], _with(10, "-inf")), "line 3:", "not finite"),
    (_wpl(HOME[:-1], _with(8, "NaN")), "line 3:", "not finite"),
    (_wpl(HOME[:-1], _with(10, "1e999")), "line 3:", "not finite"),
    (_wpl(HOME[:-1], _with(5, "1e39")), "line 3:", "overflows float32"),
    (_wpl(HOME[:-1], _with(0, "2")), "line 3:", "seq 2 out of order (expected 1)"),
    (_wpl(_with(0, "1", HOME[:-1])), "line 2:", "seq 1 out of order (expected 0)"),
    (_wpl(HOME[:-1], _with(0, "0")), "line 3:", "seq 0 out of order"),
    (_wpl(HOME[:-1], _with(1, "2")), "line 3:", "current 2 outside [0, 1]"),
    (_wpl(HOME[:-1], _with(11, "5")), "line 3:", "autocontinue 5 outside [0, 1]"),
    (_wpl(HOME[:-1], _with(2, "256")), "line 3:", "frame 256 outside [0, 255]"),
    (_wpl(HOME[:-1], _with(3, "65536")), "line 3:", "command 65536 outside"),
    (_wpl(HOME[:-1], _with(2, "15")), "line 3:", "frame 15 is not a MAV_FRAME"),
    (_wpl(HOME[:-1], _with(8, "91")), "line 3:", "latitude 91.0 deg outside [-90, 90]"),
    (_wpl(HOME[:-1], _with(9, "-180.5")), "line 3:", "longitude -180.5 deg outside"),
    (_wpl(HOME[:-1], _with(2, "1")), "line 3:", "in local frame 1 (MAV_FRAME_LOCAL_NED)"),
    (_wpl(HOME[:-1], "1\t0\t2\t178\t0\t1.5\t0\t0\t0.5\t0\t0\t1"), "line 3:",
     "x = 0.5 is not an integer"),
    (_wpl(HOME[:-1], "1\t0\t2\t178\t0\t1.5\t0\t0\t0\t3e9\t0\t1"), "line 3:",
     "outside int32"),
    (_wpl(HOME[:-1], "1\t0\t3\t16\t0\t0\t0\t0\t59.001\t10.501\t5\t1\t# note"), "line 3:",
     "14 fields"),
]


@pytest.mark.parametrize(("text", "where", "what"), WPL_REFUSALS)
def test_wpl_refusals_name_the_line(text: str, where: str, what: str) -> None:
    _refused(read_wpl, text, where, what)


def test_wpl_refuses_more_than_max_items() -> None:
    lines = [HOME[:-1]] + [_with(0, str(i)) for i in range(1, MAX_ITEMS)]
    assert len(read_wpl(_wpl(*lines))) == MAX_ITEMS
    lines.append(_with(0, str(MAX_ITEMS)))
    _refused(read_wpl, _wpl(*lines), f"line {MAX_ITEMS + 2}:", "more than 100 mission items")


def test_wpl_refuses_bytes_that_are_not_utf8() -> None:
    data = (HDR + HOME).encode() + b"1\t0\t3\t16\t0\t0\t0\t0\t59.0\xff\t10.5\t5\t1\n"
    _refused(read_wpl, data, "line 3:", "not UTF-8 text (byte 0xff at column 22)")
    _refused(read_wpl, 42, "expected", "str or bytes")


def _items() -> list[Item]:
    return read_wpl((DATA / "survey.waypoints").read_text())


@pytest.mark.parametrize(("change", "what"), [
    (lambda it: [], "no mission items"),
    (lambda it: it * 11, "more than 100"),
    (lambda it: [it[0], it[2]], "item 1: seq = 2 (expected 1)"),
    (lambda it: [it[0]._replace(param4=math.inf)], "item 0: param4 is inf: not finite"),
    (lambda it: [it[0]._replace(z=math.nan)], "item 0: z is nan: not finite"),
    (lambda it: [it[0]._replace(z=math.inf)], "not finite"),
    (lambda it: [it[0]._replace(mission_type=1)], "mission_type = 1 (expected 0)"),
    (lambda it: [it[0]._replace(x=900_000_001)], "latitude"),
    (lambda it: [it[0]._replace(x=59.0)], "x = 59.0 is not an integer"),
    (lambda it: [it[0]._replace(current=3)], "current = 3"),
    (lambda it: [it[0]._replace(param1="1")], "param1 = '1' is not a number"),
    (lambda it: [it[0]._replace(frame=1)], "local frame"),
    (lambda it: [(0, 1, 2)], "not a mission item"),
])
def test_write_wpl_refuses_what_read_wpl_would(change, what: str) -> None:
    with pytest.raises(MissionFileError, match=None) as ei:
        write_wpl(change(_items()))
    assert what in str(ei.value) and "\n" not in str(ei.value), str(ei.value)


# --- the WPL fixture -------------------------------------------------------------------------

_A, _F = 6378137.0, 1 / 298.257223563
_E2 = _F * (2 - _F)


def _ne(lat0: float, lon0: float, lat: float, lon: float) -> tuple[float, float]:
    """North, east [m] of (lat, lon) from (lat0, lon0): WGS-84 radii at lat0 (metres apart)."""
    s = 1 - _E2 * math.sin(math.radians(lat0)) ** 2
    m, n = _A * (1 - _E2) / s ** 1.5, _A / math.sqrt(s)
    return (math.radians(lat - lat0) * m,
            math.radians(lon - lon0) * n * math.cos(math.radians(lat0)))


def test_fixture_waypoints_is_a_lawnmower_in_the_fjord(tmp_path: pathlib.Path) -> None:
    path = DATA / "survey.waypoints"
    text = path.read_text()
    items = read_wpl(text)
    assert len(items) == 10
    home, wps, land = items[0], items[1:9], items[9]
    assert (home.frame, home.command) == (0, 16)
    assert abs(home.x / 1e7 - 59.0) < 0.01 and abs(home.y / 1e7 - 10.5) < 0.01
    assert all((w.frame, w.command, w.z) == (10, 16, 5.0) for w in wps)   # 5 m above terrain
    assert land.command == 21
    ne = [_ne(59.0, 10.5, w.x / 1e7, w.y / 1e7) for w in wps]
    for k in range(4):                                   # 4 legs, north-south, 100 m, 25 m apart
        (n0, e0), (n1, e1) = ne[2 * k], ne[2 * k + 1]
        assert abs(abs(n1 - n0) - 100.0) < 0.25 and abs(e1 - e0) < 0.1
        if k:
            assert abs(e0 - ne[2 * k - 1][1] - 25.0) < 0.1
            assert (n1 - n0) * (ne[2 * k - 1][0] - ne[2 * k - 2][0]) < 0   # alternating
    assert write_wpl(items) == text                      # MAVProxy's format, byte for byte
    _same_as_loader(items, _loader_items(path))


# --- QGroundControl .plan ------------------------------------------------------------------------

def test_fixture_plan_expands_the_survey() -> None:
    doc = json.loads((DATA / "survey.plan").read_text())
    items = read_qgc_plan((DATA / "survey.plan").read_bytes())
    assert [it.seq for it in items] == list(range(24))
    home = doc["mission"]["plannedHomePosition"]
    assert items[0] == Item(0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, round(home[0] * 1e7),
                            round(home[1] * 1e7), float(home[2]), 0)
    assert [it.command for it in items[:3]] == [16, 178, 16]
    inner = doc["mission"]["items"][2]["TransectStyleComplexItem"]["Items"]
    assert [it.command for it in items[3:23]] == [s["command"] for s in inner]
    assert [it.command for it in items[3:7]] == [16, 206, 16, 206]
    assert items[23].command == 20
    for it, src in zip(items[3:23], inner, strict=True):
        assert it.frame == src["frame"]
        if it.command == 16:
            assert it.frame == 10 and it.z == 5.0
            assert src["params"][3] is None and math.isnan(it.param4)  # null yaw -> NaN
            assert (it.x, it.y) == (round(src["params"][4] * 1e7), round(src["params"][5] * 1e7))
        else:
            assert (it.frame, it.x, it.y) == (2, 0, 0)
    legs = [_ne(59.0, 10.5, it.x / 1e7, it.y / 1e7) for it in items[3:23] if it.command == 16]
    assert len(legs) == 10
    for k in range(5):
        assert abs(abs(legs[2 * k + 1][0] - legs[2 * k][0]) - 100.0) < 0.01
        if k:
            assert abs(legs[2 * k][1] - legs[2 * k - 1][1] - 25.0) < 0.01


def test_drop_unsupported_keeps_the_waypoints_and_renumbers() -> None:
    items = read_qgc_plan((DATA / "survey.plan").read_text())
    kept, dropped = drop_unsupported(items, {16, 20, 21})
    assert [it.seq for it in kept] == list(range(13))
    assert [it.command for it in kept] == [16] * 12 + [20]
    assert len(dropped) == 11 and sum("206 (MAV_CMD_DO_SET_CAM_TRIGG_DIST)" in d
                                      for d in dropped) == 10
    assert dropped[0].startswith("seq 1: dropped command 178 (MAV_CMD_DO_CHANGE_SPEED)")
    assert [it._replace(seq=0) for it in kept] == \
        [it._replace(seq=0) for it in items if it.command != 206 and it.command != 178]
    assert drop_unsupported(kept, {16, 20}) == (kept, [])


def _jump_mission() -> list[Item]:
    def it(seq: int, cmd: int, p1: float = 0.0) -> Item:
        located = cmd == 16
        return Item(seq, 3 if located else 2, cmd, 0, 1, p1, 1.0, 0.0, 0.0,
                    590000000 + seq if located else 0, 105000000 if located else 0, 5.0, 0)
    return [it(0, 16), it(1, 206), it(2, 16), it(3, 206), it(4, 16), it(5, 177, 3.0)]


def test_drop_unsupported_re_aims_do_jump() -> None:
    kept, notes = drop_unsupported(_jump_mission(), {16, 177})
    assert [it.command for it in kept] == [16, 16, 16, 177]
    assert kept[3].param1 == 2.0              # old seq 3 (dropped) -> old 4 -> new 2
    assert any("DO_JUMP re-aimed from seq 3 (dropped) to old seq 4 (now 2)" in n for n in notes)
    m = _jump_mission()
    m[5] = m[5]._replace(param1=2.0)
    kept, _ = drop_unsupported(m, {16, 177})
    assert kept[3].param1 == 1.0
    m[5] = m[5]._replace(param1=9.0)
    with pytest.raises(MissionFileError, match="seq 5: DO_JUMP to seq 9, which is no item"):
        drop_unsupported(m, {16, 177})
    m = [_jump_mission()[0], _jump_mission()[5]._replace(seq=1, param1=2.0),
         _jump_mission()[1]._replace(seq=2)]
    with pytest.raises(MissionFileError, match="seq 1: DO_JUMP to seq 2, which is dropped with "
                                               "every item after it"):
        drop_unsupported(m, {16, 177})
    with pytest.raises(MissionFileError, match="item 1: seq 2"):
        drop_unsupported([m[0], m[2]], {16})


def _simple(cmd: int = 16, params: list | None = None, frame: int = 3, jid: int | None = None,
            **kw: Any) -> dict[str, Any]:
    d = {"autoContinue": True, "command": cmd, "frame": frame, "type": "SimpleItem",
         "params": params if params is not None else [0, 0, 0, None, 59.001, 10.501, 5]}
    if jid is not None:
        d["doJumpId"] = jid
    d.update(kw)
    return d


def _plan(items: list[dict] | None = None) -> dict[str, Any]:
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "firmwareType": 3, "plannedHomePosition": [59.0, 10.5, 0],
                        "items": items if items is not None else [_simple(jid=1)]}}


def _survey(ctype: str = "survey", n: int = 2) -> dict[str, Any]:
    inner = [_simple(16, [0, 0, 0, None, 59.002 + k * 1e-4, 10.5, 5], frame=10, jid=10 + k)
             for k in range(n)]
    return {"type": "ComplexItem", "complexItemType": ctype, "version": 5,
            "TransectStyleComplexItem": {"Items": inner, "version": 2}}


def test_plan_do_jump_aims_at_the_doJumpId_s_seq() -> None:
    plan = _plan([_simple(jid=1), _survey(), _simple(jid=4),
                  _simple(177, [4, 2, 0, 0, 0, 0, 0], frame=2, jid=5)])
    items = read_qgc_plan(json.dumps(plan))
    assert [it.command for it in items] == [16, 16, 16, 16, 16, 177]
    assert items[5].param1 == 4.0 and items[5].param2 == 2.0
    plan["mission"]["items"][3]["params"][0] = 1
    assert read_qgc_plan(json.dumps(plan))[5].param1 == 1.0


def test_plan_corridor_scan_and_the_older_item_format() -> None:
    old = {"autoContinue": False, "command": 16, "frame": 3, "type": "SimpleItem",
           "params": [1, 2, 3, 4], "coordinate": [59.003, 10.503, 7]}
    items = read_qgc_plan(json.dumps(_plan([_survey("CorridorScan", 3), old])))
    assert [it.seq for it in items] == [0, 1, 2, 3, 4]
    assert items[4] == Item(4, 3, 16, 0, 0, 1.0, 2.0, 3.0, 4.0, 590030000, 105030000, 7.0, 0)
    assert COMPLEX_ITEM_TYPES == ("survey", "CorridorScan")


def test_plan_nulls_that_are_read() -> None:
    plan = _plan([_simple(16, [None, None, None, None, 59.001, 10.501, 5]),
                  _simple(206, [25, 0, 1, 0, None, None, None], frame=2),
                  _simple(530, [0, 2, None, None, None, None, None], frame=2)])
    items = read_qgc_plan(json.dumps(plan))
    assert all(math.isnan(v) for v in items[1][5:9])  # null params: NaN, as QGC uploads them
    assert (items[2].x, items[2].y, items[2].z) == (0, 0, 0.0)
    assert items[3].param2 == 2.0 and math.isnan(items[3].param3)
    # a null that must be a number is the mission check's refusal, with its reason
    from autopilot.mission import check_item
    assert "acceptance radius" in check_item(items[1])[1] or "hold time" in check_item(items[1])[1]


def _mut(fn) -> str:
    plan = _plan()
    fn(plan)
    return json.dumps(plan, indent=1)


def _set(path: str, value: Any):
    """A mutation setting plan[...path...] = value (path: dotted keys / indices)."""
    def f(plan: dict) -> None:
        keys = [int(k) if k.lstrip("-").isdigit() else k for k in path.split(".")]
        obj = plan
        for k in keys[:-1]:
            obj = obj[k]
        if value is _DEL:
            del obj[keys[-1]]
        else:
            obj[keys[-1]] = value
    return f


_DEL = object()
_ITEM = "mission.items.0"

PLAN_REFUSALS = [
    ('{"fileType": "Plan",\n  "version": 1,,\n}', "line 2 column 16:", "JSON syntax error"),
    ('{"fileType": "Plan",\n "version": NaN}', "line 2:", "non-standard JSON value NaN"),
    ('{"a": [\n\n -Infinity]}', "line 3:", "non-standard JSON value -Infinity"),
    ("", "line 1:", "empty file"),
    (HDR + HOME, "line 1:", "a QGC WPL text file"),
    ("[1, 2]", "top level:", "an array where the plan object is needed"),
    (_mut(_set("fileType", "Mission")), "fileType:", "'Mission' where 'Plan' is needed"),
    (_mut(_set("fileType", _DEL)), "fileType:", "missing where 'Plan' is needed"),
    (_mut(_set("version", 2)), "version:", "only plan file version 1"),
    (_mut(_set("version", True)), "version:", "only plan file version 1"),
    (_mut(_set("version", _DEL)), "version:", "missing: only plan file version 1"),
    (_mut(_set("mission", _DEL)), "plan:", "missing 'mission'"),
    (_mut(_set("mission", [])), "mission:", "an array where an object is needed"),
    (_mut(_set("mission.version", 1)), "mission.version:", "only mission version 2"),
    (_mut(_set("mission.version", _DEL)), "mission.version:", "missing: only mission version 2"),
    (_mut(_set(f"{_ITEM}.params.0", 1e39)), "mission.items[0].params[0]:", "overflows float32"),
    (_mut(_set("mission.plannedHomePosition", _DEL)), "mission:",
     "missing 'plannedHomePosition'"),
    (_mut(_set("mission.plannedHomePosition", [59, 10.5])), "mission.plannedHomePosition:",
     "expected [latitude, longitude, altitude]"),
    (_mut(_set("mission.plannedHomePosition.0", None)), "mission.plannedHomePosition[0]:",
     "null where a number (latitude) is needed"),
    (_mut(_set("mission.plannedHomePosition.2", "0")), "mission.plannedHomePosition[2]:",
     "a string where a number (altitude) is needed"),
    (_mut(_set("mission.plannedHomePosition.1", 190)), "mission.plannedHomePosition:",
     "longitude 190.0 deg outside"),
    (_mut(_set("mission.items", [])), "mission.items:", "no mission items"),
    (_mut(_set(_ITEM, 7)), "mission.items[0]:", "a number where a mission item object"),
    (_mut(_set(f"{_ITEM}.type", "Waypoint")), "mission.items[0].type:", "'Waypoint' is not"),
    (_mut(_set(f"{_ITEM}.type", _DEL)), "mission.items[0]:", "missing 'type'"),
    (_mut(_set(f"{_ITEM}.command", _DEL)), "mission.items[0]:", "missing 'command'"),
    (_mut(_set(f"{_ITEM}.command", "16")), "mission.items[0].command:",
     "a string where an integer is needed"),
    (_mut(_set(f"{_ITEM}.frame", 1.5)), "mission.items[0].frame:", "1.5 is not an integer"),
    (_mut(_set(f"{_ITEM}.frame", 300)), "mission.items[0].frame:", "300 outside [0, 255]"),
    (_mut(_set(f"{_ITEM}.frame", 14)), "mission.items[0]:", "frame 14 is not a MAV_FRAME"),
    (_mut(_set(f"{_ITEM}.autoContinue", 1)), "mission.items[0].autoContinue:",
     "a number where true/false"),
    (_mut(_set(f"{_ITEM}.doJumpId", "a")), "mission.items[0].doJumpId:", "a string"),
    (_mut(_set(f"{_ITEM}.params", [0, 0, 0, 0, 59, 10])), "mission.items[0].params:",
     "6 where 7 values"),
    (_mut(_set(f"{_ITEM}.params", None)), "mission.items[0].params:", "null where 7 values"),
    (_mut(_set(f"{_ITEM}.params.0", "1")), "mission.items[0].params[0]:",
     "a string where a number is needed"),
    (_mut(_set(f"{_ITEM}.params.1", [1])), "mission.items[0].params[1]:", "an array"),
    (_mut(_set(f"{_ITEM}.params.2", False)), "mission.items[0].params[2]:", "a boolean"),
    (_mut(_set(f"{_ITEM}.params.4", None)), "mission.items[0].params[4]:",
     "null where a number (latitude of command 16, MAV_CMD_NAV_WAYPOINT) is needed"),
    (_mut(_set(f"{_ITEM}.params.5", None)), "mission.items[0].params[5]:", "(longitude"),
    (_mut(_set(f"{_ITEM}.params.6", None)), "mission.items[0].params[6]:", "(altitude"),
    (_mut(_set(f"{_ITEM}.params.4", 95.0)), "mission.items[0]:", "latitude 95.0 deg outside"),
    (_mut(_set(f"{_ITEM}.params.6", 12345.5)).replace("12345.5", "1e400"),
     "mission.items[0].params[6]:", "value is inf: not finite"),
    (_mut(_set(f"{_ITEM}.params.6", 10 ** 60)), "mission.items[0].params[6]:",
     "overflows float32"),
    (_mut(_set(f"{_ITEM}.params.6", 10 ** 400)), "mission.items[0].params[6]:",
     "401-digit integer overflows float32"),
    (_mut(_set(f"{_ITEM}.frame", 1)), "mission.items[0]:", "in local frame 1"),
    (_mut(_set(_ITEM, _simple(178, [1, 1.5, -1, 0, 0.5, 0, 0], frame=2))), "mission.items[0]:",
     "x (mission.items[0].params[4]) = 0.5 is not an integer"),
    (_mut(_set(_ITEM, _survey("StructureScan"))), "mission.items[0].complexItemType:",
     "'StructureScan' is not supported (supported: survey, CorridorScan"),
    (_mut(_set(_ITEM, {"type": "ComplexItem"})), "mission.items[0]:",
     "missing 'complexItemType'"),
    (_mut(_set(_ITEM, {"type": "ComplexItem", "complexItemType": "survey"})),
     "mission.items[0].TransectStyleComplexItem:", "missing"),
    (_mut(_set(_ITEM, _survey(n=0))), "mission.items[0].TransectStyleComplexItem.Items:",
     "missing or empty"),
    (_mut(_set(_ITEM, {**_survey(), "TransectStyleComplexItem": {"Items": [_survey()]}})),
     "mission.items[0].TransectStyleComplexItem.Items[0].type:",
     "'ComplexItem' where 'SimpleItem' is needed"),
    (_mut(_set(_ITEM, {**_survey(), "TransectStyleComplexItem": {"Items": [
        _simple(16, [0, 0, 0, 0, None, 10.5, 5])]}})),
     "mission.items[0].TransectStyleComplexItem.Items[0].params[4]:", "null where a number"),
    (_mut(_set("mission.items", [_simple(jid=1), _simple(177, [7, 1, 0, 0, 0, 0, 0], 2)])),
     "mission.items[1].params[0]:", "DO_JUMP target doJumpId 7 is the doJumpId of no"),
    (_mut(_set("mission.items", [_simple(jid=1), _simple(jid=1),
                                 _simple(177, [1, 1, 0, 0, 0, 0, 0], 2)])),
     "mission.items[2].params[0]:", "of more than one top-level SimpleItem"),
    (_mut(_set("mission.items", [_survey(n=MAX_ITEMS)])), "mission.items:",
     "101 mission items with home: more than 100"),
    ("[" * 100000 + "]" * 100000, "JSON not readable:", ""),
]


@pytest.mark.parametrize(("text", "where", "what"), PLAN_REFUSALS)
def test_plan_refusals_are_one_line(text: str, where: str, what: str) -> None:
    _refused(read_qgc_plan, text, where, what)


def test_plan_refuses_bytes_that_are_not_utf8_and_max_items_none_lifts_the_limit() -> None:
    data = json.dumps(_plan(), indent=1).encode().replace(b"QGroundControl", b"QGr\xe9und")
    _refused(read_qgc_plan, data, "line 4:", "not UTF-8 text (byte 0xe9")
    big = json.dumps(_plan([_survey(n=MAX_ITEMS)]))
    assert len(read_qgc_plan(big, max_items=None)) == MAX_ITEMS + 1
    assert len(read_qgc_plan(big, max_items=200)) == MAX_ITEMS + 1
    valid = json.loads(json.dumps(_plan()))
    assert read_qgc_plan(json.dumps(copy.deepcopy(valid)))[1].z == 5.0


# --- tools/plan_to_wpl.py -----------------------------------------------------------------------

def test_tool_converts_the_fixture_for_mavproxy(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "survey.waypoints"
    r = subprocess.run([sys.executable, str(TOOL), str(DATA / "survey.plan"), "-o", str(out),
                        "--drop-unsupported"], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    lines = r.stdout.splitlines()
    # the default --supported: autopilot.mission's commands; the 10 DO_SET_CAM_TRIGG_DIST go
    assert plan_to_wpl.SUPPORTED_COMMANDS is SUPPORTED_COMMANDS
    assert len(lines) == 11 and lines[-1] == f"plan_to_wpl: wrote 14 items to {out}"
    assert all("206 (MAV_CMD_DO_SET_CAM_TRIGG_DIST)" in n for n in lines[:-1])
    kept, _ = drop_unsupported(read_qgc_plan((DATA / "survey.plan").read_text()),
                               SUPPORTED_COMMANDS)
    assert [it.command for it in kept][:3] == [16, 178, 16]
    assert out.read_text() == write_wpl(kept)
    _same_as_loader(kept, _loader_items(out), tol=5)


def test_tool_keeps_unsupported_items_without_the_flag(tmp_path, capsys) -> None:
    out = tmp_path / "all.waypoints"
    assert plan_to_wpl.main([str(DATA / "survey.plan"), "-o", str(out)]) == 0
    assert len(read_wpl(out.read_text())) == 24
    notes = capsys.readouterr().out.splitlines()
    assert sum("(kept; --drop-unsupported drops it)" in n for n in notes) == 10
    out2 = tmp_path / "own.waypoints"
    assert plan_to_wpl.main([str(DATA / "survey.plan"), "-o", str(out2), "--drop-unsupported",
                             "--supported", "16,20,178"]) == 0
    assert [it.command for it in read_wpl(out2.read_text())][:3] == [16, 178, 16]


@pytest.mark.parametrize(("make", "what"), [
    (lambda d: d / "missing.plan", "missing.plan: No such file or directory"),
    (lambda d: _write(d / "bad.plan", '{"fileType": "Plan"'), "JSON syntax error"),
    (lambda d: _write(d / "wpl.plan", (DATA / "survey.waypoints").read_text()),
     "a QGC WPL text file"),
    (lambda d: _write(d / "big.plan", json.dumps(_plan(
        [_survey(n=60), _simple(206, [1, 0, 1, 0, 0, 0, 0], 2)] * 2))),
     "more than 100 (the most a mission holds) (--drop-unsupported may bring it down)"),
])
def test_tool_errors_are_one_stderr_line_and_exit_2(tmp_path, capsys, make, what) -> None:
    out = tmp_path / "out.waypoints"
    assert plan_to_wpl.main([str(make(tmp_path)), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("plan_to_wpl: error: ") and what in err, err
    assert not out.exists()


def test_tool_bad_output_and_arguments(tmp_path, capsys) -> None:
    bad_out = tmp_path / "no" / "such" / "dir.waypoints"
    assert plan_to_wpl.main([str(DATA / "survey.plan"), "-o", str(bad_out)]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    for argv in ([str(DATA / "survey.plan")], [str(DATA / "survey.plan"), "-o", "x",
                                                "--supported", "16,x"]):
        with pytest.raises(SystemExit) as ei:
            plan_to_wpl.main(argv)
        assert ei.value.code == 2
        assert capsys.readouterr().err.count("\n") == 1
    big = _write(tmp_path / "big.plan", json.dumps(_plan(
        [_survey(n=60), _simple(206, [1, 0, 1, 0, 0, 0, 0], 2)] * 2)))
    out = tmp_path / "big.waypoints"
    assert plan_to_wpl.main([str(big), "-o", str(out), "--drop-unsupported"]) == 2   # 121 kept
    big2 = _write(tmp_path / "big2.plan", json.dumps(_plan(
        [_survey(n=40), *[_simple(206, [1, 0, 1, 0, 0, 0, 0], 2)] * 70])))
    assert plan_to_wpl.main([str(big2), "-o", str(out), "--drop-unsupported"]) == 0
    assert len(read_wpl(out.read_text())) == 41


def _write(path: pathlib.Path, text: str) -> pathlib.Path:
    path.write_text(text)
    return path
