"""Modes and the parameter protocol's errors as a ground station sees them (docs/gcs.md).

The HEARTBEAT's custom_mode is what the vehicle does, in ArduSub's numbers: ALT_HOLD (2) on the
configured depth path, SURFTRAK (21) bottom following, SURFACE (9) / STABILIZE (0) while the
supervisor's surfacing / level-pitch failsafe flies it. The control law is the parameter
CTRL_TYPE, never a mode: ``mode ACRO`` (1) is UNSUPPORTED, not a law switch. ALT_HOLD <->
SURFTRAK is SB_ENABLE, refused while armed. Unknown parameters and refused values get PARAM_ERROR
(common.xml 345) besides the STATUSTEXT. A pymavlink GCS against auv-sil paced at real time."""

from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

from autopilot.params import PARAM_TABLE
from tests.support.sil_util import CASE_I, PY, Procs, wait_file

M = mavutil.mavlink
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ALT_HOLD, SURFTRAK, SURFACE, STABILIZE, ACRO, MANUAL = 2, 21, 9, 0, 1, 19
TEXTS: list[str] = []


@pytest.fixture(scope="module")
def gcs(tmp_path_factory):
    out = tmp_path_factory.mktemp("modes")
    procs = Procs()
    # GCS_ARMED_EDIT = 1: the failsafe modes' test changes FS_* rows while armed
    p = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=30", "--speed=1",
                     "--no-arm", "--no-plots", "--param=GCS_ARMED_EDIT=1", f"--out={out}"])
    ports = wait_file(out / "ports.json", proc=p)
    g = mavutil.mavlink_connection(f"udpout:127.0.0.1:{ports['gcs_port']}",
                                   source_system=255, source_component=190)
    g.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    yield g
    g.close()
    procs.close()


def _recv(g, types, cond=None, timeout=3.0):
    """The first message of ``types`` (and ``cond``) within ``timeout`` s; every STATUSTEXT
    on the way goes to TEXTS; the GCS heartbeat is kept up."""
    types = [types] if isinstance(types, str) else list(types)
    end = time.monotonic() + timeout
    next_hb = 0.0
    while time.monotonic() < end:
        if time.monotonic() >= next_hb:
            g.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_hb = time.monotonic() + 0.5
        m = g.recv_match(blocking=True, timeout=0.1)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            TEXTS.append(m.text)
        if m.get_type() in types and (cond is None or cond(m)):
            return m
    return None


def _texts() -> str:
    """The STATUSTEXTs received, chunks joined (a text beyond 50 characters comes in chunks)."""
    return "".join(TEXTS)


def _hb(g, cond, timeout=3.0):
    return _recv(g, "HEARTBEAT", lambda m: m.get_srcComponent() == 1 and cond(m), timeout)


def _mode(g, custom, base=CUSTOM, use_set_mode=False):
    """DO_SET_MODE (or SET_MODE): the COMMAND_ACK result."""
    TEXTS.clear()
    if use_set_mode:
        g.mav.set_mode_send(1, base, custom)
        cmd = M.MAVLINK_MSG_ID_SET_MODE
    else:
        g.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, base, custom, 0, 0, 0, 0, 0)
        cmd = M.MAV_CMD_DO_SET_MODE
    ack = _recv(g, "COMMAND_ACK", lambda m: m.command == cmd)
    assert ack is not None
    return ack.result


def _set(g, name, value):
    """PARAM_SET: (PARAM_ERROR or None, the PARAM_VALUE answer)."""
    TEXTS.clear()
    g.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    err = []
    pv = _recv(g, ["PARAM_VALUE", "PARAM_ERROR"],
               lambda m: (m.get_type() == "PARAM_ERROR" and err.append(m)) or
               (m.get_type() == "PARAM_VALUE" and m.param_id == name))
    return (err[0] if err else None), pv


def test_param_errors(gcs):
    g = gcs
    assert _hb(g, lambda m: True) is not None
    # read: unknown name, unknown index
    TEXTS.clear()
    g.mav.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
    e = _recv(g, "PARAM_ERROR")
    assert e is not None and e.error == M.MAV_PARAM_ERROR_DOES_NOT_EXIST
    assert e.param_id == "NO_SUCH_PARAM" and e.param_index == -1
    assert (e.target_system, e.target_component) == (255, 190)
    assert _recv(g, "STATUSTEXT", lambda m: "unknown parameter" in m.text, 1.0) is not None or \
        any("unknown parameter" in t for t in TEXTS)
    g.mav.param_request_read_send(1, 1, b"", 999)
    e = _recv(g, "PARAM_ERROR")
    assert e is not None and e.error == M.MAV_PARAM_ERROR_DOES_NOT_EXIST and e.param_index == 999
    # a known one still reads
    g.mav.param_request_read_send(1, 1, b"GUID_K1", -1)
    assert _recv(g, "PARAM_VALUE", lambda m: m.param_id == "GUID_K1") is not None
    # set: unknown name, out of bounds, not an integer, NaN; then a good one
    g.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    e = _recv(g, "PARAM_ERROR")
    assert e.error == M.MAV_PARAM_ERROR_DOES_NOT_EXIST and e.param_id == "NO_SUCH_PARAM"
    idx = list(PARAM_TABLE)
    for name, value in (("GUID_K1", 1000.0), ("CTRL_TYPE", 1.5), ("CTRL_TYPE", 7.0),
                        ("GUID_K1", float("nan"))):
        e, pv = _set(g, name, value)
        assert e is not None and e.error == M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE, (name, value)
        assert e.param_id == name and e.param_index == idx.index(name)
        assert pv.param_value == pytest.approx(PARAM_TABLE[name].default)  # unchanged
        assert "refused" in _texts(), TEXTS
    e, pv = _set(g, "GUID_K1", 2.0)
    assert e is None and pv.param_value == pytest.approx(2.0)


def test_modes_disarmed(gcs):
    g = gcs
    hb = _hb(g, lambda m: True)
    assert not hb.base_mode & ARMED and hb.base_mode & CUSTOM
    assert hb.custom_mode == ALT_HOLD  # the configured depth path, also while disarmed
    # the law is not a mode
    for mode in (ACRO, STABILIZE, MANUAL):
        assert _mode(g, mode) == M.MAV_RESULT_UNSUPPORTED, mode
        assert "unsupported" in _texts() and "CTRL_TYPE" in _texts(), TEXTS
    # AUTO (3) and GUIDED (4) are the 3-D vehicle's (docs/missions.md): not this one's
    assert _mode(g, 3) == M.MAV_RESULT_UNSUPPORTED
    assert "3-D vehicle" in _texts(), TEXTS
    assert _mode(g, 4) == M.MAV_RESULT_UNSUPPORTED
    assert _mode(g, ACRO, base=0) == M.MAV_RESULT_DENIED  # no custom mode flag
    g.mav.param_request_read_send(1, 1, b"CTRL_TYPE", -1)
    assert _recv(g, "PARAM_VALUE", lambda m: m.param_id == "CTRL_TYPE").param_value == 2
    # the mode it is in; bottom following and back (SB_ENABLE), disarmed
    assert _mode(g, ALT_HOLD) == M.MAV_RESULT_ACCEPTED
    assert _mode(g, SURFTRAK) == M.MAV_RESULT_ACCEPTED
    g.mav.param_request_read_send(1, 1, b"SB_ENABLE", -1)
    assert _recv(g, "PARAM_VALUE", lambda m: m.param_id == "SB_ENABLE").param_value == 1
    assert _hb(g, lambda m: m.custom_mode == SURFTRAK) is not None
    assert _mode(g, SURFTRAK, use_set_mode=True) == M.MAV_RESULT_ACCEPTED
    assert _mode(g, ALT_HOLD, use_set_mode=True) == M.MAV_RESULT_ACCEPTED
    assert _hb(g, lambda m: m.custom_mode == ALT_HOLD) is not None
    # the law is a parameter: changed disarmed
    e, pv = _set(g, "CTRL_TYPE", 1.0)
    assert e is None and pv.param_value == 1
    e, pv = _set(g, "CTRL_TYPE", 2.0)
    assert e is None and pv.param_value == 2
    assert _hb(g, lambda m: True).custom_mode == ALT_HOLD  # the law is not in the mode


def test_modes_armed(gcs):
    g = gcs
    g.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = _recv(g, "COMMAND_ACK", lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    hb = _hb(g, lambda m: m.base_mode & ARMED)
    assert hb.custom_mode == ALT_HOLD, hb
    assert _mode(g, ALT_HOLD) == M.MAV_RESULT_ACCEPTED
    assert _mode(g, SURFTRAK) == M.MAV_RESULT_DENIED
    assert "disarm first" in _texts(), TEXTS
    assert _mode(g, ACRO) == M.MAV_RESULT_UNSUPPORTED
    for name, value in (("CTRL_TYPE", 1.0), ("SB_ENABLE", 1.0), ("FZ_N_MF", 2.0)):
        e, pv = _set(g, name, value)
        assert e is not None and e.error == M.MAV_PARAM_ERROR_PERMISSION_DENIED, name
        assert pv.param_value == PARAM_TABLE[name].default
        assert "disarm first" in _texts(), TEXTS
    assert _hb(g, lambda m: True).custom_mode == ALT_HOLD


def test_failsafe_modes(gcs):
    """A failsafe action is a mode of its own: SURFACE (the default envelope action), or
    STABILIZE (level pitch: FS_ACT_ENV = 1); while it flies, ALT_HOLD is refused."""
    g = gcs
    e, _pv = _set(g, "FS_PITCH_DEG", 1.0)  # a safety row, taken armed: GCS_ARMED_EDIT = 1
    assert e is None
    hb = _hb(g, lambda m: m.custom_mode == SURFACE, timeout=5.0)
    assert hb is not None and hb.base_mode & ARMED
    assert hb.system_status == M.MAV_STATE_CRITICAL
    assert _mode(g, SURFACE) == M.MAV_RESULT_ACCEPTED  # the mode it is in
    assert _mode(g, ALT_HOLD) == M.MAV_RESULT_DENIED
    assert "failsafe SURFACE active" in _texts(), TEXTS
    e, _pv = _set(g, "FS_ACT_ENV", 1.0)  # neutral: hold level pitch
    assert e is None
    assert _hb(g, lambda m: m.custom_mode == STABILIZE) is not None
    # disarmed: the fin is neutral, the mode is the path source again
    g.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
    hb = _hb(g, lambda m: not m.base_mode & ARMED)
    assert hb.custom_mode == ALT_HOLD
