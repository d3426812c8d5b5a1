#!/usr/bin/env python3
"""CAN hop latency on a real SocketCAN bus (run it where vcan0 exists: tools/with-vcan).

    tools/with-vcan -- .venv/bin/python tools/bench_can.py [--channel vcan0] [-n 2000]

1. raw: python-can socketcan ping-pong between two processes (this one and an echo child):
   round trip median / p99, and the hop = round trip / 2.
2. servo: the autopilot's ServoLink against an ``auv-servo --clock lockstep`` process: one
   FIN_CMD out, the FIN_STATUS of the next step back (encode, CRC, send, the servo's decode,
   model step, encode, send, decode): what a lockstep control step pays for the CAN leg.
3. SIL with CAN in the loop (``--sil-duration`` s, 0 skips): ``auv-sil --servo`` at 100 Hz,
   its real-time factor and wall time per step, beside the floor set by the hops one step needs
   (at least three one-way hops: plant -> autopilot on UDP, autopilot -> servo and servo ->
   plant on CAN), each measured in this same run as half a raw round trip between two
   processes, plus the in-process compute of a step (core + plant + codecs).
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
PING, PONG = 0x7A0, 0x7A1


def pct(xs: list[float], p: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(math.ceil(p / 100 * len(s))) - 1)]


def echo(channel: str) -> int:
    import can

    bus = can.Bus(interface="socketcan", channel=channel,
                  can_filters=[{"can_id": PING, "can_mask": 0x7FF}])
    print("ready", flush=True)
    try:
        while True:
            m = bus.recv(timeout=5.0)
            if m is None:
                return 0
            if bytes(m.data) == b"\xff" * 8:
                return 0
            bus.send(can.Message(arbitration_id=PONG, data=m.data, is_extended_id=False))
    finally:
        bus.shutdown()


def raw(channel: str, n: int) -> list[float]:
    import can

    child = subprocess.Popen([sys.executable, __file__, "--echo", "--channel", channel],
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready"
    bus = can.Bus(interface="socketcan", channel=channel,
                  can_filters=[{"can_id": PONG, "can_mask": 0x7FF}])
    rtt = []
    try:
        for i in range(n + 50):
            data = i.to_bytes(4, "little") + bytes(4)
            t0 = time.perf_counter()
            bus.send(can.Message(arbitration_id=PING, data=data, is_extended_id=False))
            m = bus.recv(timeout=2.0)
            t1 = time.perf_counter()
            assert m is not None and bytes(m.data) == data, f"lost a frame: {i} {m}"
            if i >= 50:  # warm-up
                rtt.append(t1 - t0)
        bus.send(can.Message(arbitration_id=PING, data=b"\xff" * 8, is_extended_id=False))
    finally:
        bus.shutdown()
        child.wait(5)
    return rtt


def servo(channel: str, n: int) -> list[float]:
    from autopilot.runtime.servo_link import ServoLink, open_bus

    ready = pathlib.Path(f"/tmp/bench_can_servo_{os.getpid()}.ready")
    proc = subprocess.Popen([sys.executable, "-m", "sim_plant.processes.servo_node", "--clock", "lockstep",
                             "--channel", channel, "--ready-file", str(ready)], cwd=ROOT)
    while not ready.exists():
        assert proc.poll() is None, "auv-servo exited"
        time.sleep(0.01)
    ready.unlink()
    link = ServoLink(open_bus("socketcan", channel), lockstep=True)
    rtt = []
    h = 0.005
    try:
        for k in range(n + 50):
            t0 = time.perf_counter()
            link.send_command(math.radians(10 * math.sin(k * h)), k * h, step=k)
            st = link.wait_step(k + 1, (k + 1) * h, wall_timeout_s=2.0)
            t1 = time.perf_counter()
            assert st is not None, f"no status for step {k + 1}"
            if k >= 50:
                rtt.append(t1 - t0)
    finally:
        link.close()
        proc.terminate()
        proc.wait(5)
    return rtt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--channel", default="vcan0")
    ap.add_argument("-n", type=int, default=2000)
    ap.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--sil-duration", type=float, default=20.0,
                    help="simulated s of the SIL run with CAN (0: skip)")
    a = ap.parse_args(argv)
    if a.echo:
        return echo(a.channel)
    where = "UML guest" if os.environ.get("WITH_VCAN_GUEST") else "host kernel"
    print(f"CAN latency on {a.channel} ({where}, kernel {platform.release()}, "
          f"python-can socketcan, {a.n} round trips after 50 warm-up)")
    us = 1e6
    r = raw(a.channel, a.n)
    raw_rtt = r
    print(f"  raw ping-pong:   round trip median {statistics.median(r) * us:7.0f} us, "
          f"p99 {pct(r, 99) * us:7.0f} us; hop (half) median "
          f"{statistics.median(r) * us / 2:6.0f} us, p99 {pct(r, 99) * us / 2:6.0f} us")
    s = servo(a.channel, max(200, a.n // 4))
    print(f"  servo lockstep:  FIN_CMD -> FIN_STATUS median {statistics.median(s) * us:7.0f} us,"
          f" p99 {pct(s, 99) * us:7.0f} us (codec + servo model + two hops)")
    if a.sil_duration > 0:
        import json
        import tempfile

        from bench_sil import udp_floor

        from sim_plant.closed_loop import RunSpec, run
        from sim_plant.link import link_scenario
        from sim_plant.processes.servo_node import ServoConfig

        u = udp_floor(2000)
        sc = link_scenario(RunSpec(duration_s=a.sil_duration, servo=ServoConfig(),
                                    params={"CTRL_RATE_HZ": 100.0}))
        t0 = time.perf_counter()
        res = run(sc)
        comp = (time.perf_counter() - t0) / res.summary["steps"] * us
        with tempfile.TemporaryDirectory() as d:
            out = pathlib.Path(d)
            w0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "sim_plant.processes.sil", "--servo", "--quiet",
                                "--no-plots", "--param=CTRL_RATE_HZ=100",
                                f"--duration={a.sil_duration}", f"--out={out}"],
                               capture_output=True, text=True, timeout=600)
            wall = time.perf_counter() - w0
            if r.returncode != 0:
                print(f"  SIL with CAN: failed: {r.stderr.strip()}")
                return 1
            s = json.loads((out / "summary.json").read_text())
        plant = s["timing_us_per_step"]["plant"]
        step = plant["step_wall"]
        floor = u["median_us"] / 2 + statistics.median(raw_rtt) * us + comp
        print(f"  SIL with CAN in the loop, 100 Hz, {a.sil_duration:g} s: real-time factor "
              f"x{s['sil']['rtf']:.1f} (whole run incl. start-up x{a.sil_duration / wall:.1f}); "
              f"wall per step {step:.0f} us")
        print(f"  floor: UDP hop {u['median_us'] / 2:.0f} us + 2 CAN hops "
              f"{statistics.median(raw_rtt) * us:.0f} us + in-process compute {comp:.0f} us "
              f"= {floor:.0f} us; step / floor = {step / floor:.2f} (goal <= 2; >= 20x real time "
              "on a host with native vcan)")
    print("  notes: a 1 Mbit/s CAN bus adds ~130 us of wire time per 8-byte frame (111-135 bits);"
          " vcan has none. Inside User-Mode Linux every system call is a ptrace round trip, so"
          " the figures are several times those of a native vcan0.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
