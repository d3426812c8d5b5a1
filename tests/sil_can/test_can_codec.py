"""Fin-servo CAN protocol: codec back to back, bad frames, counters, the servo model, and the
servo node against the autopilot's link on python-can's ``virtual`` bus (the servo's failsafes
are the supervisor's: tests/core/test_supervisor.py)."""

from __future__ import annotations

import math
import threading

import can
import pytest

from autopilot.runtime import servo_codec as sc
from autopilot.runtime.servo_link import ServoLink
from sim_plant.processes.servo_node import (
    ServoConfig,
    ServoModel,
    ServoNode,
    _move,
    main,
    parse_fault,
)


def frame(fid, data, **kw) -> can.Message:
    return can.Message(arbitration_id=fid, data=data, is_extended_id=kw.pop("ext", False), **kw)


# --- DBC and encoding -------------------------------------------------------------------------

def test_dbc_layout() -> None:
    db = sc.database()
    assert {m.frame_id: m.name for m in db.messages} == {
        0x201: "FIN_CMD", 0x181: "FIN_STATUS", 0x701: "FIN_HEARTBEAT", 0x281: "FIN_ALERT",
        0x301: "FIN_CMD_AUTH", 0x381: "FIN_SRV_AUTH",
        0x202: "RUD_CMD", 0x182: "RUD_STATUS"}  # the 3-D rudder pair's (issue 24)
    for rud, elev in (("RUD_CMD", "FIN_CMD"), ("RUD_STATUS", "FIN_STATUS")):  # same layouts
        assert [(g.name, g.start, g.length, g.scale, g.is_signed) for g in
                db.get_message_by_name(rud).signals] == [
            (g.name, g.start, g.length, g.scale, g.is_signed) for g in
            db.get_message_by_name(elev).signals]
    for m in db.messages:
        assert m.length == 8 and not m.is_extended_frame
        if m.frame_id in sc.AUTH_IDS:  # FRESHNESS + MAC: the MAC is the integrity check
            assert [(g.name, g.start, g.length) for g in m.signals] == [
                ("FRESHNESS", 0, 32), ("MAC", 32, 32)]
            continue
        assert m.get_signal_by_name("CRC").start == 56
        assert m.get_signal_by_name("COUNTER").length == 4
    a = db.get_message_by_name("FIN_CMD").get_signal_by_name("CMD_ANGLE")
    assert (a.scale, a.minimum, a.maximum, a.length, a.is_signed) == (0.01, -180, 180, 16, True)


def test_crc8_check_value() -> None:
    assert sc.crc8(b"123456789") == 0x4B  # CRC-8/SAE-J1850 check value


@pytest.mark.parametrize("angle", [-180.0, -179.99, -30.0, -0.01, 0.0, 0.01, 12.34, 179.99, 180.0])
@pytest.mark.parametrize("counter", [0, 7, 15])
@pytest.mark.parametrize("step", [0, 1, 2**32 - 1])
def test_command_round_trip_at_limits(angle, counter, step) -> None:
    for enable in (False, True):
        for lockstep in (False, True):
            c = sc.Command(angle, enable, counter, step, lockstep)
            data = sc.encode_command(c)
            assert len(data) == 8
            got = sc.Decoder(accept=[sc.CMD_ID]).decode(frame(sc.CMD_ID, data))
            assert got == c


def test_round_trip_exact_to_resolution() -> None:
    dec = sc.Decoder(accept=[sc.CMD_ID], check_counter=False)
    for i in range(-18000, 18001, 7):
        x = i / 100 + 0.0049 * math.sin(i)  # off the grid by less than half a step
        got = dec.decode(frame(sc.CMD_ID, sc.encode_command(sc.Command(x))))
        assert abs(got.angle_deg - x) <= 0.005 + 1e-9
        assert got.angle_deg == round(i / 100, 2)


def test_status_and_heartbeat_round_trip() -> None:
    dec = sc.Decoder()
    for k, (m, t, state, faults) in enumerate([
            (-180.0, 180.0, 0, 0), (180.0, -180.0, 1, sc.FAULT_STUCK), (0.01, 30.0, 2, 0x0F),
            (-12.5, 0.0, 3, sc.FAULT_ANY)]):
        s = sc.Status(m, t, state, faults, k, 250 + k)
        got = dec.decode(frame(sc.STATUS_ID, sc.encode_status(s)))
        want_faults = faults | (sc.FAULT_ANY if faults & 0x0F else 0)
        assert got == sc.Status(m, t, state, want_faults, k, 250 + k)
        assert got.state_name == sc.STATE_NAMES[state]
    for h in (sc.Heartbeat(0, 0.0, -40, 0.0, 0, 0), sc.Heartbeat(65535, 12.75, 125, 25.5, 255, 1)):
        assert dec.decode(frame(sc.HEARTBEAT_ID, sc.encode_heartbeat(h))) == h


@pytest.mark.parametrize("bad", [
    sc.Command(180.01), sc.Command(-180.01), sc.Command(math.nan), sc.Command(math.inf),
    sc.Command(-math.inf), sc.Command(0.0, counter=16), sc.Command(0.0, counter=-1),
    sc.Command(0.0, step=2**32), sc.Command(0.0, step=-1), sc.Command("1"),  # type: ignore[arg-type]
    sc.Status(0.0, 180.5), sc.Status(math.nan, 0.0), sc.Status(0.0, 0.0, state=4),
    sc.Status(0.0, 0.0, faults=0x10), sc.Heartbeat(current_a=12.8), sc.Heartbeat(voltage_v=-0.1),
    sc.Heartbeat(temperature_c=126), sc.Heartbeat(uptime_s=65536), sc.Heartbeat(counter=16),
])
def test_out_of_range_refused_on_encode(bad) -> None:
    with pytest.raises(ValueError):
        sc.encode(bad)


# --- decoding bad frames ----------------------------------------------------------------------

def test_bad_frames_counted_and_dropped() -> None:
    dec = sc.Decoder(accept=[sc.CMD_ID])
    good = sc.encode_command(sc.Command(5.0, True, 1, 10))

    def crc(fid, b):
        b = bytearray(b)
        b[7] = sc._crc_of(fid, b)
        return bytes(b)

    bad = [
        (frame(sc.CMD_ID, good, is_error_frame=True), "error_frame"),
        (frame(sc.CMD_ID, None, is_remote_frame=True, dlc=8), "remote_frame"),
        (frame(sc.CMD_ID, good, is_fd=True), "fd_frame"),
        (frame(sc.CMD_ID, good, ext=True), "extended_id"),
        (frame(0x123, good), "unknown_id"),
        (frame(sc.STATUS_ID, good), "unknown_id"),
        (frame(sc.CMD_ID, good[:7]), "wrong_length"),
        (frame(sc.CMD_ID, b""), "wrong_length"),
        (frame(sc.CMD_ID, good[:7] + bytes([good[7] ^ 0xFF])), "bad_crc"),
        (frame(sc.CMD_ID, crc(sc.CMD_ID, good[:2] + bytes([good[2] | 0x08]) + good[3:])),
         "reserved_bits"),
        (frame(sc.CMD_ID, crc(sc.CMD_ID, (20000).to_bytes(2, "little") + good[2:])),
         "out_of_range"),
    ]
    for msg, reason in bad:
        assert dec.decode(msg) is None, reason
        assert dec.last_reason == reason
    for _, reason in bad:
        assert dec.counters[reason] >= 1
    assert dec.counters["ok"] == 0
    assert dec.refused() == len(bad)
    assert dec.decode(frame(sc.CMD_ID, good)) == sc.Command(5.0, True, 1, 10)


def test_counter_repeated_stale_lost_resync() -> None:
    dec = sc.Decoder(accept=[sc.CMD_ID])

    def send(counter):
        return dec.decode(frame(sc.CMD_ID, sc.encode_command(sc.Command(1.0, counter=counter))))

    assert send(5) is not None  # first frame synchronises
    assert send(5) is None and dec.last_reason == "repeated_counter"
    assert send(6) is not None
    assert send(4) is None and dec.last_reason == "stale_counter"  # an old frame
    assert send(9) is not None and dec.counters["lost"] == 2  # 7, 8 missed
    assert send(9) is None
    # wrap-around 15 -> 0 is a normal step
    for c in (10, 11, 12, 13, 14, 15, 0, 1):
        assert send(c) is not None, c
    # a sender that restarted its counter: stale three times, then followed
    for c in (10, 11, 12):
        assert send(c) is None and dec.last_reason == "stale_counter"
    assert send(13) is not None
    assert send(14) is not None
    assert dec.counters["repeated_counter"] == 2 and dec.counters["stale_counter"] == 4
    dec.reset_counters()
    assert send(3) is not None  # after a reset, whatever comes


def test_counter_tracker_bounds() -> None:
    with pytest.raises(ValueError):
        sc.CounterTracker(max_delta=15)


# --- the servo model --------------------------------------------------------------------------

def test_move_is_the_exact_lag_and_ramp() -> None:
    # pure lag
    assert _move(0.0, 20.0, 0.1, 0.1, math.inf) == pytest.approx(20 * (1 - math.exp(-1)), abs=1e-12)
    # ramp at 100 deg/s until |e| = R lambda = 10 deg, then exponential
    assert _move(0.0, 30.0, 0.1, 0.1, 100.0) == pytest.approx(10.0, abs=1e-12)
    assert _move(0.0, 30.0, 0.3, 0.1, 100.0) == pytest.approx(30 - 10 * math.exp(-1), abs=1e-12)
    # splitting the interval gives the same answer (exact solution)
    x = 0.0
    for _ in range(30):
        x = _move(x, 30.0, 0.01, 0.1, 100.0)
    assert x == pytest.approx(30 - 10 * math.exp(-1), abs=1e-9)
    assert _move(0.0, 5.0, 0.01, 0.0, math.inf) == 5.0
    assert _move(0.0, 5.0, 0.01, 0.0, 100.0) == pytest.approx(1.0)


def test_model_states_timeout_safe_angle_and_faults() -> None:
    m = ServoModel(ServoConfig(cmd_timeout_s=0.2, safe_angle_deg=-5.0))
    assert m.state == 0
    m.command(0.0, 50.0, True)  # clipped at the 30 deg limit
    assert m.state == 1 and m.tracked() == 30.0
    m.advance(0.19)
    assert m.state == 1
    m.advance(0.25)
    assert m.state == 3 and m.tracked() == -5.0
    m.advance(2.0)
    assert m.x == pytest.approx(-5.0, abs=1e-3)
    m.command(2.0, 10.0, True)
    assert m.state == 1
    m.command(2.1, 10.0, False)
    assert m.state == 0
    x = m.x
    m.advance(3.0)
    assert m.x == x and m.state == 0  # disabled: no timeout, the fin stays

    s = ServoModel(ServoConfig(report_faults=True), (parse_fault("stuck@1.0"),))
    s.command(0.0, 10.0, True)
    s.advance(1.0)
    x = s.x
    for k in range(1, 100):
        s.command(1.0 + 0.01 * k, -10.0, True)
    assert s.x == x  # stuck
    assert s.state == 2  # SAFE after 0.5 s of overcurrent
    assert s.fault_bits() & sc.FAULT_STUCK
    s.command(2.0, 0.0, True)
    assert s.state == 2  # latched
    s.command(2.01, 0.0, False)
    s.command(2.02, 0.0, True)
    assert s.state == 1

    o = ServoModel(ServoConfig(cmd_timeout_s=5.0), (parse_fault("offset=4"),))
    o.command(0.0, 10.0, True)
    o.advance(2.0)
    assert o.x == pytest.approx(14.0, abs=1e-6) and o.tracked() == 10.0 and o.fault_bits() == 0


def test_parse_fault() -> None:
    assert parse_fault("stuck") == parse_fault("stuck@0")
    f = parse_fault("offset=-3@2.5")
    assert (f.kind, f.value, f.t_on) == ("offset", -3.0, 2.5)
    assert parse_fault("slow").value == 5.0
    for bad in ("melt", "stuck=3", "slow=0", "offset=nan", "silent@-1", "offset=x"):
        with pytest.raises(ValueError):
            parse_fault(bad)


def test_cli_bad_usage(capsys) -> None:
    assert main(["--fault", "melt"]) == 2
    assert "auv-servo: error" in capsys.readouterr().err
    assert main(["--period", "0"]) == 2
    assert main(["--safe-angle", "40"]) == 2
    capsys.readouterr()
    # the options issue 22 added: one line naming the option, exit 2, before any bus is opened
    for bad, says in ((["--tlog-epoch", "abc"], "--tlog-epoch"),
                      (["--tlog-epoch", "-1"], "--tlog-epoch"),
                      (["--protocol", "dronecan", "--unitless-deg", "nan"], "--unitless-deg"),
                      (["--conflict-angle", "nan"], "conflict angle"),
                      (["--conflict-angle", "400"], "conflict angle")):
        assert main(bad) == 2, bad
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("auv-servo: error: ") and says in err, \
            (bad, err)


# --- node and link on the virtual bus ---------------------------------------------------------

@pytest.fixture
def vbus():
    name = f"t{threading.get_ident()}-{id(object())}"
    buses = [can.Bus(interface="virtual", channel=name) for _ in range(2)]
    yield buses
    for b in buses:
        b.shutdown()


def _run_lockstep(bus, model, period, duration):
    node = ServoNode(bus, model, period_s=period, lockstep=True)
    th = threading.Thread(target=node.run_lockstep, args=(duration, 2.0), daemon=True)
    th.start()
    return node, th


def test_lockstep_node_follows_the_exact_model(vbus) -> None:
    h = 0.01
    node, th = _run_lockstep(vbus[1], ServoModel(ServoConfig(rate_limit_dps=100.0)), h, 0.5)
    link = ServoLink(vbus[0], lockstep=True)
    ref = ServoModel(ServoConfig(rate_limit_dps=100.0))
    for k in range(50):
        t = k * h
        cmd = 25.0 if k < 30 else -10.0
        link.send_command(math.radians(cmd), t, step=k)
        st = link.wait_step(k + 1, t + h, wall_timeout_s=2.0)
        ref.command(t, cmd, True)
        ref.advance(t + h)
        assert st is not None and st.step_lsb == (k + 1) & 0xFF
        assert st.meas_deg == round(ref.x, 2), k
        assert st.state == sc.STATE_ENABLED and not st.faults
        assert link.status == st and link.t_status == t + h
        assert link.fin_angle_rad == pytest.approx(math.radians(st.meas_deg))
    th.join(2.0)
    assert not th.is_alive()
    assert node.decoder.counters["ok"] == 50 and node.decoder.refused() == 0
    assert link.decoder.counters["ok"] >= 50


def test_lockstep_gap_applies_the_timeout_in_sim_time(vbus) -> None:
    h = 0.01
    _, th = _run_lockstep(vbus[1], ServoModel(ServoConfig(cmd_timeout_s=0.2, safe_angle_deg=3.0)),
                          h, 1.0 + h)
    link = ServoLink(vbus[0], lockstep=True)
    link.send_command(math.radians(20.0), 0.0, step=0)
    assert link.wait_step(1, h, 2.0).state == sc.STATE_ENABLED
    # next command only at step 100 (1 s later): the servo went to TIMEOUT at 0.2 s and moved
    # to its safe angle; the new command resumes tracking. A jump of 100 steps is beyond the
    # servo's acceptance window (16): it is taken only after a quiet period of the command
    # timeout in wall time (the sender paused: a restart), never at once (a forged frame)
    import time

    time.sleep(0.25)
    link.send_command(math.radians(20.0), 1.0, step=100, enable=True)
    st = link.wait_step(101, 1.0 + h, 2.0)
    assert st.state == sc.STATE_ENABLED
    ref = ServoModel(ServoConfig(cmd_timeout_s=0.2, safe_angle_deg=3.0))
    ref.command(0.0, 20.0, True)
    ref.command(1.0, 20.0, True)
    ref.advance(1.01)
    assert st.meas_deg == round(ref.x, 2)
    assert ref.x < 10.0  # it had gone back towards 3 deg
    th.join(2.0)
    assert not th.is_alive()


def test_lockstep_gap_inside_the_window_is_integrated_at_once(vbus) -> None:
    h = 0.02
    _, th = _run_lockstep(vbus[1], ServoModel(ServoConfig(cmd_timeout_s=0.2, safe_angle_deg=3.0)),
                          h, 0.32 + h)
    link = ServoLink(vbus[0], lockstep=True)
    link.send_command(math.radians(20.0), 0.0, step=0)
    assert link.wait_step(1, h, 2.0).state == sc.STATE_ENABLED
    link.send_command(math.radians(20.0), 0.32, step=16)  # 16 steps: the edge of the window
    st = link.wait_step(17, 0.32 + h, 2.0)
    ref = ServoModel(ServoConfig(cmd_timeout_s=0.2, safe_angle_deg=3.0))
    ref.command(0.0, 20.0, True)
    ref.command(0.32, 20.0, True)
    ref.advance(0.34)
    assert st is not None and st.meas_deg == round(ref.x, 2)
    th.join(2.0)


def test_link_clips_and_handles_nonfinite(vbus) -> None:
    link = ServoLink(vbus[0])
    c = link.send_command(math.radians(500.0), 0.0)
    assert c.angle_deg == 180.0 and link.clipped == 1
    c = link.send_command(math.nan, 0.01)
    assert c.angle_deg == 180.0 and link.nonfinite == 1
    assert [link.last_frame.data[2] >> 4] == [1]
    rx = vbus[1].recv(1.0), vbus[1].recv(1.0)
    dec = sc.Decoder(accept=[sc.CMD_ID])
    assert [dec.decode(m).counter for m in rx] == [0, 1]


def test_realtime_node_timeout_on_virtual_bus(vbus) -> None:
    import time

    node = ServoNode(vbus[1], ServoModel(ServoConfig(cmd_timeout_s=0.1, safe_angle_deg=-2.0)),
                     period_s=0.01, lockstep=False)
    th = threading.Thread(target=node.run_realtime, args=(1.2,), daemon=True)
    th.start()
    link = ServoLink(vbus[0])
    t0 = time.monotonic()
    states = []
    while time.monotonic() - t0 < 1.0:
        now = time.monotonic() - t0
        if now < 0.5:
            link.send_command(math.radians(15.0), now)
        for st in link.poll(now):
            states.append((now, st.state, st.meas_deg))
        time.sleep(0.01)
    th.join(2.0)
    assert any(s == sc.STATE_ENABLED and m > 14.0 for _, s, m in states)
    late = [s for t, s, _ in states if t > 0.75]
    assert late and all(s == sc.STATE_TIMEOUT for s in late)
    assert states[-1][2] == pytest.approx(-2.0, abs=0.5)
