"""The fin-servo CAN link cannot be hijacked (docs/can-security.md): forged FIN_CMD frames do not
lock out the genuine sender, a second sender of a frame id is detected on both ends
(``ServoLink.conflict`` -> the supervisor's SERVO_CONFLICT), optional SecOC-style
authentication, and auv-servo's bad command-line input.

The node runs in a thread on python-can's ``virtual`` bus (no vcan needed); a third bus object
on the same channel plays the attacker (its frames reach both the servo and the autopilot's
link, as on a real bus)."""

from __future__ import annotations

import math
import threading
import time

import can
import pytest

from autopilot.runtime import servo_codec as sc
from autopilot.runtime.servo_link import ServoLink
from sim_plant.processes.servo_node import ServoConfig, ServoModel, ServoNode, main


@pytest.fixture
def vbus():
    name = f"sec{threading.get_ident()}-{id(object())}"
    buses = [can.Bus(interface="virtual", channel=name) for _ in range(3)]
    yield buses  # autopilot, servo, attacker
    for b in buses:
        b.shutdown()


def forged_cmd(angle_deg: float, counter: int, step: int, lockstep: bool = True) -> can.Message:
    data = sc.encode_command(sc.Command(angle_deg, True, counter & 0x0F, step % 2**32, lockstep))
    return can.Message(arbitration_id=sc.CMD_ID, data=data, is_extended_id=False)


def forged_status(meas: float, counter: int, step_lsb: int, faults: int = 0) -> can.Message:
    data = sc.encode_status(sc.Status(meas, meas, sc.STATE_ENABLED, faults, counter & 0x0F,
                                      step_lsb & 0xFF))
    return can.Message(arbitration_id=sc.STATUS_ID, data=data, is_extended_id=False)


#: the command guard alone (``--on-conflict refuse``): what these tests check is the guard's
#: acceptance; the default latches SAFE on a second commander (tests/sil_can/test_can_takeover.py)
REFUSE = ServoConfig(on_conflict="refuse")


def _lockstep_node(bus, h: float, duration: float, stall: float = 2.0,
                   cfg: ServoConfig | None = None, **kw) -> tuple[ServoNode, threading.Thread]:
    node = ServoNode(bus, ServoModel(cfg or ServoConfig()), period_s=h, lockstep=True, **kw)
    th = threading.Thread(target=node.run_lockstep, args=(duration, stall), daemon=True)
    th.start()
    return node, th


# --- item 1: one forged frame must never lock out the genuine sender ------------------------

@pytest.mark.parametrize("far", [10**6, 2**32 - 1, 2**32 - 5, 17, 40])
def test_one_far_step_frame_does_not_lock_out_the_lockstep_servo(vbus, far) -> None:
    """The probe's case: one spoofed FIN_CMD with a far-ahead STEP (and the counter the genuine
    sender uses next) mid-run. Every genuine command must still be answered, the fin must
    follow the genuine commands exactly, and the forged frame must be counted."""
    ap, srv, evil = vbus
    h = 0.005
    node, th = _lockstep_node(srv, h, 100 * h, cfg=REFUSE)
    link = ServoLink(ap, lockstep=True)
    ref = ServoModel(ServoConfig())
    for k in range(100):
        t = k * h
        if k == 40:  # the forged frame, just before the genuine command of step 40
            evil.send(forged_cmd(30.0, link.counter, k + far))
            time.sleep(0.01)
        cmd = 10.0 * math.sin(0.1 * k)
        link.send_command(math.radians(cmd), t, step=k)
        st = link.wait_step(k + 1, t + h, wall_timeout_s=2.0)
        ref.command(t, round(cmd, 2), True)
        ref.advance(t + h)
        assert st is not None, f"no status for step {k + 1}: the genuine sender is locked out"
        assert st.meas_deg == round(ref.x, 2), (k, st.meas_deg, ref.x)
    th.join(2.0)
    assert not th.is_alive()
    assert node.stats["steps"] == 100
    g = node.guard.counts  # 2**32 - 1 ahead is the last step again, 2**32 - 5 an old one
    assert g["far_step"] + g["old_step"] + g["same_seq"] == 1 and g["conflicts"] == 1
    assert g["adopted"] == 0 and g["accepted"] == 100
    # both ends report the second sender: the autopilot saw a FIN_CMD it did not send, and the
    # servo told it (FIN_ALERT) that it refused a conflicting command
    assert link.conflict
    s = link.stats()
    assert s["conflict_foreign_cmd"] == 1 and s["servo_conflicts"] >= 1, s


def test_a_few_forged_frames_are_refused_and_the_genuine_sender_keeps_the_servo(vbus) -> None:
    """A burst of forged frames with consistent far steps, one forged frame before each genuine
    command (interleaved): never adopted, the genuine stream is accepted every time."""
    ap, srv, evil = vbus
    h = 0.005
    node, th = _lockstep_node(srv, h, 60 * h, cfg=REFUSE)
    link = ServoLink(ap, lockstep=True)
    for k in range(60):
        if 20 <= k < 30:
            evil.send(forged_cmd(-30.0, link.counter + 3, 5000 + k))
            time.sleep(0.002)
        link.send_command(math.radians(5.0), k * h, step=k)
        st = link.wait_step(k + 1, (k + 1) * h, wall_timeout_s=2.0)
        assert st is not None and st.tracked_deg == 5.0, (k, st)
    th.join(2.0)
    assert node.guard.counts["far_step"] == 10 and node.guard.counts["adopted"] == 0
    assert node.guard.counts["conflicts"] == 10 and link.conflict


def test_forged_far_step_is_never_applied_by_the_realtime_servo(vbus) -> None:
    """Real time: the forged frame (counter 7 ahead of the genuine sender's: the most a counter
    check accepts) with a far STEP. Before: acted upon at once (the fin went to the forged
    angle) and the genuine sender's next frames were refused as stale."""
    ap, srv, evil = vbus
    node = ServoNode(srv, ServoModel(ServoConfig(cmd_timeout_s=0.5, on_conflict="refuse")),
                     period_s=0.005, lockstep=False)
    th = threading.Thread(target=node.run_realtime, args=(1.0,), daemon=True)
    th.start()
    link = ServoLink(ap)
    seen: list[tuple[float, sc.Status]] = []
    t0 = time.monotonic()
    k = 0
    forged_at = None
    while time.monotonic() - t0 < 0.8:
        now = time.monotonic() - t0
        if forged_at is None and now > 0.3:
            evil.send(forged_cmd(-25.0, link.counter + 6, 10**6 + k, lockstep=False))
            forged_at = now
            time.sleep(0.05)  # the genuine sender is quiet a moment: would the servo follow?
        link.send_command(math.radians(10.0), now, step=k)
        k += 1
        seen.extend((now, st) for st in link.poll(now))
        time.sleep(0.005)
    th.join(2.0)
    assert forged_at is not None and seen
    assert all(st.tracked_deg != -25.0 for _, st in seen), "the forged command was applied"
    late = [st for t, st in seen if t > forged_at + 0.1]
    assert late and all(st.tracked_deg == 10.0 and st.state == sc.STATE_ENABLED for st in late)
    assert node.guard.counts["conflicts"] >= 1
    assert link.conflict and link.stats()["conflict_foreign_cmd"] == 1


# --- items 2 and 3: a second sender of FIN_STATUS is detected --------------------------------

def _status_frame(counter: int, meas: float = 1.0, step_lsb: int = 0, faults: int = 0):
    return forged_status(meas, counter, step_lsb, faults)


def test_link_flags_a_foreign_fin_cmd_only_once_it_sends_commands() -> None:
    link = ServoLink(None)
    other = forged_cmd(3.0, 0, 0, lockstep=False)
    link.handle(other, 0.0)  # a reader that never commands (the plant) does not own FIN_CMD
    assert not link.conflict
    link.send_command(0.0, 0.0)
    link.handle(forged_cmd(3.0, 5, 7, lockstep=False), 0.01)
    assert link.conflict and link.stats()["conflict_foreign_cmd"] == 1


def test_spoofed_status_with_a_fault_bit_is_detected_as_a_second_source() -> None:
    """A forged FIN_STATUS with the counter the servo uses next and FAULT_STUCK: the genuine
    frame with the same counter (different bytes) then arrives -> conflict."""
    link = ServoLink(None)
    t = 0.0
    for c in range(5):
        t += 0.005
        link.handle(_status_frame(c), t)
    link.handle(_status_frame(5, 1.0, 0, sc.FAULT_STUCK | sc.FAULT_ANY), t + 0.001)
    assert not link.conflict  # one frame alone is indistinguishable from the servo's
    link.handle(_status_frame(5), t + 0.005)  # the genuine one
    assert link.conflict and link.stats()["conflict_status_counter"] == 1


def test_interleaved_status_streams_are_a_conflict_but_a_lone_retransmission_is_not() -> None:
    link = ServoLink(None)
    frames = [_status_frame(c) for c in range(4)]
    for i, f in enumerate(frames):
        link.handle(f, 0.005 * i)
    link.handle(frames[-1], 0.02)  # the same bytes again: a retransmission, not a conflict
    assert not link.conflict
    link.handle(_status_frame(12, 7.0), 0.021)  # behind the stream: a second source
    link.handle(_status_frame(4), 0.025)
    assert link.conflict and link.stats()["conflict_status_stale"] >= 1


def test_servo_counts_a_foreign_status_source(vbus) -> None:
    """A second node sending FIN_STATUS (the servo never receives its own frames): the servo
    reports it in FIN_ALERT and the autopilot's link latches the conflict."""
    ap, srv, evil = vbus
    h = 0.005
    node, th = _lockstep_node(srv, h, 20 * h)
    link = ServoLink(ap, lockstep=True)
    for k in range(20):
        if k == 5:
            evil.send(_status_frame(9, 2.0, 3))
            time.sleep(0.01)
        link.send_command(0.0, k * h, step=k)
        assert link.wait_step(k + 1, (k + 1) * h, 2.0) is not None
    th.join(2.0)
    assert node.guard.counts["foreign_status"] == 1
    assert link.conflict


# --- item 6: auv-servo's bad input: one line, exit 2, no hang --------------------------------

@pytest.mark.parametrize("argv", [
    ["--stall-timeout", "nan"], ["--stall-timeout", "-1"], ["--stall-timeout", "inf"],
    ["--period", "nan"], ["--duration", "nan"], ["--duration", "-3"], ["--lambda", "nan"],
    ["--timeout", "-1"], ["--rate-limit", "nan"], ["--bitrate", "-5"],
    ["--log", "/proc/x/can.log"], ["--summary", "/proc/nonexistent/s.json"],
    ["--ready-file", "/proc/x"], ["--interface", "nosuchbus"],
])
def test_bad_servo_options_give_one_line_and_exit_2(argv, capsys, tmp_path) -> None:
    t0 = time.monotonic()
    rc = main(["--clock", "lockstep", "--interface", "virtual", "--channel",
               f"bad{id(argv)}", *argv])
    err = capsys.readouterr().err
    assert rc == 2, (argv, rc, err)
    assert time.monotonic() - t0 < 5.0
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("auv-servo: error: "), err
    assert "Traceback" not in err


def test_bad_output_paths_directory_read_only_and_unknown_format(capsys, tmp_path) -> None:
    """A directory, a read-only file system (/proc, /sys: refused even to root, which this
    machine's tests run as, so a chmod'ed directory would not do), a log format python-can
    does not know: one line, exit 2, before joining the bus."""
    for opt, val in (("--log", str(tmp_path)), ("--summary", str(tmp_path)),
                     ("--ready-file", str(tmp_path)), ("--log", "/sys/x.log"),
                     ("--summary", "/proc/version"), ("--ready-file", "/sys/ready"),
                     ("--log", str(tmp_path / "x.nosuchformat")),
                     ("--can-key", str(tmp_path / "missing.key")),
                     ("--step-window", "0"), ("--step-window", "x")):
        rc = main(["--interface", "virtual", "--channel", "badpath", opt, val,
                   "--duration", "0.01"])
        err = capsys.readouterr().err
        assert rc == 2, (opt, val, rc, err)
        assert err.count("\n") == 1 and err.startswith("auv-servo: error: "), err
    assert list(tmp_path.iterdir()) == []  # nothing left behind


# --- fault injection by composition: FaultyBus --can-spoof-at ---------------------------------

def test_faulty_bus_spoof_is_refused_and_reported_back_by_the_servo(vbus) -> None:
    """--can-spoof-at: the forged far-step frame is refused, the servo latches SAFE (STATE 2,
    the fin to its +5 deg conflict angle, the genuine commands ignored but still answered in
    lockstep) and reports the conflict in FIN_ALERT."""
    from sim_plant.processes.harness._bus import FaultyBus
    from sim_plant.processes.harness.faults import CanFaultConfig

    ap, srv, _ = vbus
    h = 0.005
    node, th = _lockstep_node(srv, h, 60 * h)
    fb = FaultyBus(ap, CanFaultConfig(spoof_at=0.1))
    link = ServoLink(fb, lockstep=True)
    for k in range(60):
        link.send_command(math.radians(3.0), k * h, step=k)
        st = link.wait_step(k + 1, (k + 1) * h, 2.0)
        assert st is not None, k
        if k < 20:
            assert st.tracked_deg == 3.0 and st.state == sc.STATE_ENABLED, k
        else:
            assert st.tracked_deg == 5.0 and st.state == sc.STATE_SAFE, k
    th.join(2.0)
    assert fb.counts["spoofed"] == 1 and node.guard.counts["far_step"] == 1
    assert node.summary()["safe"]["latched"] and abs(node.model.x - 5.0) < 0.5
    # the forged frame left on the autopilot's own socket (no echo): the servo's FIN_ALERT
    # told the link
    s = link.stats()
    assert link.conflict and s["conflict_servo_reported"] == 1 and s["conflict_foreign_cmd"] == 0
    assert s["servo_conflicts"] == 1


# --- item 4: authentication (SecOC style) ------------------------------------------------------

KEY = bytes(range(32))


def _auth_pair(key: bytes, fv: int, cmd: sc.Command) -> list[can.Message]:
    data = sc.encode_command(cmd)
    signer = sc.Signer(key, sc.CMD_AUTH_ID, fv0=fv - 1)
    return [can.Message(arbitration_id=sc.CMD_ID, data=data, is_extended_id=False),
            can.Message(arbitration_id=sc.CMD_AUTH_ID, data=signer.sign(sc.CMD_ID, data),
                        is_extended_id=False)]


def test_authenticated_lockstep_link_refuses_forged_replayed_and_badly_signed_frames(vbus):
    ap, srv, evil = vbus
    h = 0.005
    node, th = _lockstep_node(srv, h, 80 * h, key=KEY)
    link = ServoLink(ap, lockstep=True, key=KEY)
    ref = ServoModel(ServoConfig())
    recorded: list[can.Message] = []
    for k in range(80):
        t = k * h
        if k == 20:  # unauthenticated, at the very step the genuine sender sends next
            evil.send(forged_cmd(-30.0, link.counter, k))
        if k == 30:  # a replay of the genuine pair of step 10
            for m in recorded:
                evil.send(m)
        if k == 40:  # the right layout, the wrong key
            for m in _auth_pair(b"x" * 32, 10**4, sc.Command(-30.0, True, 0, k, True)):
                evil.send(m)
        if k == 50:  # a forged status with a fault bit and no authenticator
            evil.send(forged_status(0.0, 9, k + 1, sc.FAULT_STUCK | sc.FAULT_ANY))
        time.sleep(0.002)
        cmd = 8.0 if k < 40 else -4.0
        link.send_command(math.radians(cmd), t, step=k)
        if k == 10:
            recorded = [link.last_frame, link.last_auth_frame]
        st = link.wait_step(k + 1, t + h, wall_timeout_s=2.0)
        ref.command(t, cmd, True)
        ref.advance(t + h)
        assert st is not None, k
        assert st.meas_deg == round(ref.x, 2) and not st.faults, (k, st)
    th.join(2.0)
    a = node.verifier.counts
    assert a["auth_ok"] == 80 and a["auth_replay"] == 1 and a["auth_bad_mac"] == 1
    assert a["auth_missing"] >= 1  # the unauthenticated forged command
    assert node.guard.counts["accepted"] == 80 and node.guard.counts["same_seq"] == 0
    la = link.verifier.counts
    assert la["auth_ok"] >= 80 and la["auth_missing"] >= 1  # the forged status never used
    assert link.status.faults == 0
    assert link.conflict  # the replayed and forged FIN_CMD frames it did not send


def test_unauthenticated_peer_gets_nothing_done(vbus) -> None:
    """A servo with a key ignores an autopilot without one (and says so in FIN_ALERT)."""
    ap, srv, _ = vbus
    h = 0.005
    node, th = _lockstep_node(srv, h, 10 * h, stall=0.3, key=KEY)
    link = ServoLink(ap, lockstep=True)
    for k in range(5):
        link.send_command(0.1, k * h, step=k)
        assert link.wait_step(k + 1, (k + 1) * h, 0.2) is None
    th.join(3.0)  # the servo stalls (exit 3) with no command it could act on
    assert not th.is_alive()
    assert node.guard.counts["accepted"] == 0 and node.verifier.counts["auth_missing"] >= 1
    link.poll(1.0)
    assert link.alert is not None and link.alert.auth_on and link.alert.auth_fails >= 1


def test_freshness_is_reconstructed_across_the_32_bit_wrap() -> None:
    signer = sc.Signer(KEY, sc.CMD_AUTH_ID, fv0=2**32 - 3)
    ver = sc.Verifier(KEY)
    for i in range(6):
        data = sc.encode_command(sc.Command(1.0, True, i, i, True))
        ver.hold(sc.CMD_ID, data, i)
        got = ver.check(signer.sign(sc.CMD_ID, data))
        assert got is not None and got[2] == i
    assert ver.last_fv == 2**32 + 3 and ver.counts["auth_ok"] == 6
    # the authenticator of a frame that was never held, garbage, a duplicate
    assert ver.check(bytes(8)) is None and ver.counts["auth_bad_mac"] == 1
    assert ver.check(b"\x01") is None and ver.counts["auth_bad_mac"] == 2
    data = sc.encode_command(sc.Command(1.0, True, 0, 7, True))
    ver.hold(sc.CMD_ID, data, 7)
    auth = signer.sign(sc.CMD_ID, data)
    assert ver.check(auth) is not None and ver.check(auth) is None
    assert ver.counts["auth_duplicate"] == 1


def test_can_key_file_convention(tmp_path) -> None:
    from autopilot.runtime.servo_link import load_can_key

    (tmp_path / "raw").write_bytes(KEY)
    (tmp_path / "hex").write_text(KEY.hex() + "\n")
    (tmp_path / "pass").write_text("correct horse\n")
    (tmp_path / "empty").write_text("  \n")
    assert load_can_key(str(tmp_path / "raw")) == KEY == load_can_key(str(tmp_path / "hex"))
    assert len(load_can_key(str(tmp_path / "pass"))) == 32
    with pytest.raises(ValueError, match="CAN key"):
        load_can_key(str(tmp_path / "empty"))
    with pytest.raises(OSError):
        load_can_key(str(tmp_path / "missing"))
    with pytest.raises(ValueError):
        sc.derive_can_key(b"short")


@pytest.mark.parametrize("gap_s, conflict", [(0.118, False), (0.001, True)])
def test_a_gap_the_queue_dropped_is_not_a_second_source(gap_s, conflict) -> None:
    """Real time, the link's socket queue overflowed while the node could not read: 24
    FIN_STATUS were dropped (counter 3 -> 12: stale to the tracker), the next one is read right
    after the last queued one. Stamped by the interface 118 ms after it: the servo's stream
    going on, no conflict; stamped 1 ms after it: a second source."""
    link = ServoLink(None)
    t_bus = 100.0
    for c in range(4):
        t_bus += 0.005
        f = _status_frame(c)
        f.timestamp = t_bus
        link.handle(f, 0.005 * c)
    f = _status_frame(12)
    f.timestamp = t_bus + gap_s
    link.handle(f, 0.02)  # processed one tick later on the node's own clock
    assert link.conflict is conflict
    assert link.stats()["conflict_status_stale"] == int(conflict)
