"""Benchmark of the SIL link: lockstep real-time factor, time per hop, the UDP floor, and a
real-time run's overruns and jitter.

    python tools/bench_sil.py [--rate 100] [--duration 60] [--runs 3] [--realtime 60]
                              [--realtime-rate 100] [--out DIR]

1. a lockstep ``auv-sil`` run (Case I, saturated) at ``--rate`` Hz: real-time factor of the
   plant's loop (and of the whole run with process start-up), CPU time per step of each hop
   (``time.thread_time``: excludes the time a process is preempted by its peer), the wall
   time per step, and what is left for the kernel's UDP transport and the context switches
   (``--runs`` runs: the run of median real-time factor is detailed, min/median/max printed;
   plus the CPU time of the hot-path codec against pymavlink's pack/decode);
2. the floor: a raw UDP round trip between two Python processes on 127.0.0.1 (one lockstep
   step needs exactly one round trip: sample -> command), and the in-process step (core +
   plant + float32 encoding, ``closed_loop.run``);
3. a real-time run of ``--realtime`` s at ``--realtime-rate`` Hz (100): overruns and the wake-up lateness /
   period jitter percentiles of the autopilot's loop (0 skips it).
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PY = sys.executable
CASE_I = ["--controller=saturated", "--initial=-4,15,0"]

_ECHO = """
import socket
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
while True:
    d, a = s.recvfrom(2048)
    if d == b"q":
        break
    s.sendto(d[:93], a)
"""


def udp_floor(n: int = 5000) -> dict:
    """Round trips of a 245-byte datagram (ODOMETRY-sized) answered with 93 bytes (the
    HIL_ACTUATOR_CONTROLS size) between two processes."""
    srv = subprocess.Popen([PY, "-c", _ECHO], stdout=subprocess.PIPE, text=True)
    try:
        port = int(srv.stdout.readline())
        c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        c.bind(("127.0.0.1", 0))
        c.settimeout(2.0)
        msg = b"x" * 245
        ts = []
        for _ in range(n):
            t = time.perf_counter()
            c.sendto(msg, ("127.0.0.1", port))
            c.recvfrom(2048)
            ts.append(time.perf_counter() - t)
        c.sendto(b"q", ("127.0.0.1", port))
    finally:
        srv.wait(5)
    ts.sort()
    return {"median_us": ts[n // 2] * 1e6, "mean_us": statistics.fmean(ts) * 1e6,
            "p99_us": ts[int(0.99 * n)] * 1e6}


def in_process(rate: float, duration: float) -> float:
    from sim_plant.closed_loop import RunSpec, run
    from sim_plant.link import link_scenario

    sc = link_scenario(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0),
                                duration_s=duration, params={"CTRL_RATE_HZ": rate}))
    t = time.perf_counter()
    res = run(sc)
    return (time.perf_counter() - t) / res.summary["steps"] * 1e6


def codec_us(n: int = 20000) -> dict:
    """CPU time of the hot-path codec per call [us]: the fast codec and pymavlink's."""
    from autopilot.runtime import mavlink_codec as codec

    mav = codec.mavlink.MAVLink(None, 1, 1)
    dec = codec.DatagramDecoder(codec.mavlink.MAVLink(None, 2, 1))
    slow = codec.DatagramDecoder(codec.mavlink.MAVLink(None, 2, 1), fast=False)
    args = (1_000_000, -4.0, 15.0, 0.01, 1.5, 0.01, 0.001)
    dgram = codec.encode_fin_status(0, 1, 1, 10, 0.01) + codec.encode_odometry(1, 1, 1, *args)

    def t(f):
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        return (time.perf_counter() - t0) / n * 1e6

    # MAVLink 2 signing of the plant link (--plant-signing-key): each decode needs a fresh
    # datagram (the same one again is a replay), so a pool is signed beforehand
    sg = codec.LinkSigning(bytes(range(32)))
    sdec = codec.DatagramDecoder(codec.mavlink.MAVLink(None, 2, 1))
    sdec.signing = codec.LinkSigning(bytes(range(32)))
    fin_p, odo_p = codec.fin_status_payload(10, 0.01), codec.odometry_payload(*args)

    def signed():
        return (codec.FIN_STATUS_CODEC.frame_signed(fin_p, 0, 1, 1, sg)
                + codec.ODOMETRY_CODEC.frame_signed(odo_p, 1, 1, 1, sg))

    pool = iter([signed() for _ in range(n)])
    out = {"pack_sample_signed_fast": t(signed),
           "decode_sample_signed_fast": t(lambda: sdec.decode_sample_signed(next(pool)))}
    if sdec.bad_total or sdec.signing.counts["signed_ok"] != 2 * n:
        raise RuntimeError("bench: signed decode refused a genuine datagram")
    return {**out, "pack_sample_fast": t(lambda: codec.encode_fin_status(0, 1, 1, 10, 0.01)
                                         + codec.encode_odometry(1, 1, 1, *args)),
            "pack_sample_pymavlink": t(lambda: codec.fin_status_message(10, 0.01).pack(mav)
                                       + codec.odometry_message(*args).pack(mav)),
            "decode_sample_fast": t(lambda: dec.decode(dgram)),
            "decode_sample_hot": t(lambda: dec.decode_sample(dgram)),
            "decode_sample_pymavlink": t(lambda: slow.decode(dgram))}


def sil(out: Path, *extra) -> tuple[dict, float]:
    t = time.perf_counter()
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--no-plots", "--quiet",
                        f"--out={out}", *extra], capture_output=True, text=True, timeout=900)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        sys.exit(f"bench: auv-sil failed: {r.stderr.strip()}")
    return json.loads((out / "summary.json").read_text()), wall


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--realtime", type=float, default=60.0, help="s of real-time run (0: skip)")
    p.add_argument("--realtime-rate", type=float, default=100.0,
                   help="control rate of the real-time run [Hz]")
    p.add_argument("--runs", type=int, default=3,
                   help="lockstep runs; the run of median real-time factor is detailed")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    base = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_sil_"))
    base.mkdir(parents=True, exist_ok=True)

    runs = []
    for i in range(max(1, a.runs)):
        d = base / ("lockstep" if i == 0 else f"lockstep{i}")
        s_i, wall_i = sil(d, f"--duration={a.duration}", f"--param=CTRL_RATE_HZ={a.rate:g}")
        pl_i = json.loads((d / "plant" / "plant_summary.json").read_text())
        runs.append((pl_i["rtf"], s_i, wall_i, pl_i))
    ranked = sorted(runs, key=lambda r: r[0])
    _, s, wall, pl = ranked[len(ranked) // 2]
    floor = udp_floor()
    inproc = in_process(a.rate, min(a.duration, 20.0))
    steps = s["steps"]
    tp = s["timing_us_per_step"]["plant"]
    ta = s["timing_us_per_step"]["autopilot"]
    step_wall = tp["step_wall"]
    cpu_p = tp["pack_send"] + tp["decode"] + tp["integrate"] + tp["cpu_other"]
    cpu_a = ta["decode"] + ta["core"] + ta["send"] + ta["log_telemetry"]
    transport = step_wall - cpu_p - cpu_a
    print(f"lockstep SIL, Case I saturated, {steps} steps at {a.rate:g} Hz "
          f"({a.duration:g} s simulated)")
    print(f"  real-time factor: x{pl['rtf']:.1f} (plant loop, {pl['wall_s']:.2f} s wall); "
          f"x{steps / a.rate / wall:.1f} with process start-up ({wall:.2f} s)")
    print(f"  wall time per step: {step_wall:.1f} us (max {tp['max_step_wall']:.0f} us)")
    print("  CPU time per step and hop [us]:")
    print(f"    plant:     pack+send sample {tp['pack_send']:.1f}, receive+decode command "
          f"{tp['decode']:.1f}, RK4 integrate+log {tp['integrate']:.1f}, loop {tp['cpu_other']:.1f}"
          f"  (sum {cpu_p:.1f})")
    print(f"    autopilot: receive+decode+check sample {ta['decode']:.1f}, core step "
          f"{ta['core']:.1f}, pack+send command {ta['send']:.1f}, log+telemetry "
          f"{ta['log_telemetry']:.1f}  (sum {cpu_a:.1f})")
    print(f"    left for UDP transport, wake-ups, context switches: {transport:.1f}")
    print(f"  floor: raw UDP round trip between two processes: median {floor['median_us']:.1f} us, "
          f"mean {floor['mean_us']:.1f} us, p99 {floor['p99_us']:.1f} us (1 round trip per step)")
    print(f"  in-process step (core + plant + float32 encoding): {inproc:.1f} us")
    print(f"  runs: {len(runs)}, real-time factor of the plant loop min/median/max: "
          f"x{ranked[0][0]:.1f}/x{pl['rtf']:.1f}/x{ranked[-1][0]:.1f}; wall per step "
          f"min/median/max: {min(r[1]['timing_us_per_step']['plant']['step_wall'] for r in runs):.1f}"
          f"/{step_wall:.1f}/"
          f"{max(r[1]['timing_us_per_step']['plant']['step_wall'] for r in runs):.1f} us")
    cod = codec_us()
    print(f"  codec per sample datagram (ACTUATOR_OUTPUT_STATUS + ODOMETRY) [us]: pack "
          f"{cod['pack_sample_fast']:.1f} (pymavlink {cod['pack_sample_pymavlink']:.1f}), decode "
          f"{cod['decode_sample_fast']:.1f} (pymavlink {cod['decode_sample_pymavlink']:.1f}); "
          f"hot-path decode {cod['decode_sample_hot']:.1f}, signed: pack "
          f"{cod['pack_sample_signed_fast']:.1f}, hot-path decode "
          f"{cod['decode_sample_signed_fast']:.1f}")
    print(f"  step / (round trip + in-process step) = "
          f"{step_wall / (floor['mean_us'] + inproc):.2f}; transport share / round trip = "
          f"{transport / floor['mean_us']:.2f}")
    result = {"lockstep": {"rate_hz": a.rate, "steps": steps, "rtf_loop": pl["rtf"],
                           "rtf_with_startup": steps / a.rate / wall, "step_wall_us": step_wall,
                           "plant_cpu_us": tp, "autopilot_cpu_us": ta,
                           "transport_us": transport},
              "udp_floor": floor, "in_process_step_us": inproc, "codec_us": cod,
              "runs": [{"rtf_loop": r[0], "step_wall_us": r[1]["timing_us_per_step"]["plant"]
                        ["step_wall"]} for r in runs]}
    if a.realtime > 0:
        r, _ = sil(base / "realtime", f"--duration={a.realtime}", "--clock=realtime",
                   f"--param=CTRL_RATE_HZ={a.realtime_rate:g}")
        rt = r["realtime"]
        lat, jit = rt["wake_lateness_us"], rt["period_jitter_us"]
        print(f"real-time SIL, {a.realtime:g} s at {r['rate_hz']:g} Hz: {rt['ticks']} ticks, "
              f"overruns {rt['overruns']} (ticks skipped {rt['ticks_skipped']}), ticks without "
              f"a new sample {rt['ticks_without_new_sample']}")
        print(f"  wake-up lateness p50/p99/max: {lat['p50']:.0f}/{lat['p99']:.0f}/{lat['max']:.0f}"
              f" us; period jitter p50/p99/max: {jit['p50']:.0f}/{jit['p99']:.0f}/"
              f"{jit['max']:.0f} us")
        result["realtime"] = rt
    (base / "bench.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"details: {base / 'bench.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
