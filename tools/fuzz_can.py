#!/usr/bin/env python3
"""Fuzz the CAN input paths: the autopilot's servo link (FIN_STATUS / FIN_HEARTBEAT decoding,
counters, and the failsafe supervisor fed from it), and the servo's command path (FIN_CMD decoding into the servo model).

Inputs: frames with random ids (the protocol's and others), lengths, flags (extended, remote,
error, FD) and bytes; and *valid* frames (right id, length and CRC-8, random signal bits and
counters) so the fuzzer gets past the checksum into the range and counter checks. After every
frame: nothing raised, every accepted angle is finite and within +-180 deg, the servo model's
state is finite, and the command the autopilot would send is finite.

    python tools/fuzz_can.py --n 1000000       # the longer run; CI runs 20000
    python tools/fuzz_can.py --spoof 2000      # spoofing runs (CI runs 150)

Spoofing (:func:`run_spoof`, docs/can-security.md): the in-process lockstep chain
(sim_plant.models.servo_chain: the servo node's acceptance, the autopilot's and the plant's links)
with random bursts of a second sender's frames interleaved with the genuine stream: FIN_CMD
far ahead or behind, inside the window, at the same step, replays of genuine frames, random
counters; FIN_STATUS with random counters and fault bits. Asserted per burst: no exception,
no NaN; the genuine sender is never locked out (after a burst, at most CONFIRM + 1 = 4 genuine
commands go unanswered, then every one is answered again); a burst with a frame that is not a
harmless copy (a retransmission) is counted as a conflict by the servo and latches the
autopilot link's ``conflict``.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time

import can

from autopilot.params import Params
from autopilot.runtime import servo_codec as sc
from autopilot.runtime.servo_link import ServoLink
from autopilot.supervisor import SupervisorInput, SupervisorState, supervise
from sim_plant.processes.servo_node import ServoConfig, ServoModel

IDS = (sc.CMD_ID, sc.STATUS_ID, sc.HEARTBEAT_ID)


def frame(rnd: random.Random) -> can.Message:
    k = rnd.random()
    if k < 0.5:  # valid checksum: random payload bits under a correct CRC-8
        fid = rnd.choice(IDS)
        data = bytearray(rnd.randrange(256) for _ in range(8))
        data[7] = sc._crc_of(fid, data)
        return can.Message(arbitration_id=fid, data=bytes(data), is_extended_id=False)
    fid = rnd.choice(IDS + (rnd.randrange(0x800), rnd.randrange(1 << 29)))
    n = rnd.choice((0, 1, 7, 8, 8, 8, rnd.randrange(0, 9)))
    ext = fid > 0x7FF or rnd.random() < 0.05
    return can.Message(arbitration_id=fid, data=bytes(rnd.randrange(256) for _ in range(n)),
                       is_extended_id=ext, is_remote_frame=rnd.random() < 0.03,
                       is_error_frame=rnd.random() < 0.03)


def run(n: int, seed: int = 1) -> dict:
    rnd = random.Random(seed)
    link = ServoLink(None, lockstep=False)
    servo_rx = sc.Decoder(accept=(sc.CMD_ID,))
    model = ServoModel(ServoConfig(rate_limit_dps=120.0))
    params, sup = Params(), SupervisorState()
    accepted = 0
    t = 0.0
    for _ in range(n):
        t += 0.005
        m = frame(rnd)
        obj = link.handle(m, t)
        if isinstance(obj, sc.Status):
            accepted += 1
            assert math.isfinite(obj.meas_deg) and abs(obj.meas_deg) <= 180.0, obj
            assert math.isfinite(link.fin_angle_rad)
        stt = link.status
        sup, dec = supervise(params, sup, SupervisorInput(
            t, True, t, servo_link=True, servo_t=link.t_status, servo_cmd=0.0,
            servo_meas=link.fin_angle_rad or 0.0, servo_fault=bool(stt is not None and stt.faults)))
        assert dec.fin_override is None or math.isfinite(dec.fin_override), dec
        cmd = servo_rx.decode(m)
        if cmd is not None:
            accepted += 1
            assert math.isfinite(cmd.angle_deg) and abs(cmd.angle_deg) <= 180.0, cmd
            model.command(t, cmd.angle_deg, cmd.enable)
        model.advance(t)
        assert math.isfinite(model.x) and abs(model.x) <= model.cfg.limit_deg + 1e-9, model.x
        sent = link.send_command(rnd.choice((0.1, math.nan, math.inf, -1e9, 1e-300)), t)
        assert math.isfinite(sent.angle_deg)
    refused = link.decoder.refused() + servo_rx.refused()
    return {"frames": n, "accepted": accepted, "refused": refused,
            "reasons_autopilot": {k: v for k, v in link.decoder.counters.items() if v},
            "reasons_servo": {k: v for k, v in servo_rx.counters.items() if v}}


#: the most genuine commands a burst may leave unanswered (CommandGuard.confirm + 1)
MAX_LOCKOUT = 4


class _RandomSpoofer:
    """Random forged frames (see run_spoof) for ServoChain; ``plan[k]``: frames before k."""

    def __init__(self, rnd: random.Random) -> None:
        self.rnd = rnd
        self.plan: dict[int, list[can.Message]] = {}

    def frames(self, k: int, link, h: float, sent: dict[int, bytes]) -> list[can.Message]:
        return self.plan.pop(k, [])

    def burst(self, k: int, link, sent: dict[int, bytes]) -> list[can.Message]:
        r = self.rnd
        out = []
        for _ in range(r.randint(1, 6)):
            kind = r.choice(("far", "behind", "window", "same", "replay", "status", "status"))
            if kind == "replay" and sent:
                data = sent[r.choice(sorted(sent))]
                out.append(can.Message(arbitration_id=sc.CMD_ID, data=data,
                                       is_extended_id=False))
                continue
            if kind in ("status", "replay"):
                st = sc.Status(r.uniform(-30, 30), r.uniform(-30, 30), r.randrange(4),
                               r.choice((0, sc.FAULT_STUCK, sc.FAULT_SLOW | sc.FAULT_ANY)),
                               r.randrange(16), r.randrange(256))
                out.append(can.Message(arbitration_id=sc.STATUS_ID, data=sc.encode_status(st),
                                       is_extended_id=False))
                continue
            step = {"far": k + r.randint(17, 2**31), "behind": k - r.randint(1, 10**6),
                    "window": k + r.randint(1, 16), "same": k}[kind]
            cmd = sc.Command(round(r.uniform(-30, 30), 2), r.random() < 0.9, r.randrange(16),
                             step % (1 << 32), True)
            out.append(can.Message(arbitration_id=sc.CMD_ID, data=sc.encode_command(cmd),
                                   is_extended_id=False))
        return out


def run_spoof(n_runs: int, seed: int = 1, steps: int = 300) -> dict:
    """``n_runs`` lockstep runs of ``steps`` control steps (h = 5 ms), each with 1-4 bursts
    at random steps; raises AssertionError on a lockout, an unreported conflict, a NaN."""
    from sim_plant.models.servo_chain import ServoChain

    rnd = random.Random(seed)
    worst = 0
    bursts = conflicts = forged = 0
    for _ in range(n_runs):
        spoofer = _RandomSpoofer(rnd)
        ch = ServoChain(ServoConfig(), 0.005, (spoofer,))
        starts = sorted(rnd.sample(range(20, steps - 40), rnd.randint(1, 4)))
        k_burst = None
        missed = 0
        for k in range(steps):
            if starts and k == starts[0]:
                starts.pop(0)
                g = ch.node.guard
                before = (g.counts["conflicts"], g.counts["retransmission"] + g.counts["resent"])
                spoofer.plan[k] = spoofer.burst(k, ch.autopilot, ch.sent)
                n_forged = len(spoofer.plan[k])
                k_burst, missed = k, 0
            cmd = math.radians(10.0 * math.sin(0.03 * k))
            a = ch.step(k, cmd)
            if a is not None:
                assert math.isfinite(a) and abs(a) <= math.radians(30.0) + 1e-9, a
            assert math.isfinite(ch.model.x)
            if k_burst is not None:
                if k == k_burst:
                    bursts += 1
                    forged += n_forged
                    g = ch.node.guard
                    harmless = g.counts["retransmission"] + g.counts["resent"] - before[1]
                    if n_forged > harmless:
                        # a forged frame was refused as a conflict, or got in and the genuine
                        # command was then refused as one; the link saw a FIN_CMD or a status
                        # it did not expect
                        assert g.counts["conflicts"] > before[0] or a is None, g.counts
                        assert ch.autopilot.conflict
                        conflicts += 1
                if a is None:
                    missed += 1
                    assert missed <= MAX_LOCKOUT, (k, k_burst, dict(ch.node.guard.counts))
                elif k > k_burst:
                    worst = max(worst, missed)
                    k_burst = None
        # after the last burst, every genuine command answered again
        assert k_burst is None, "still locked out at the end of the run"
    return {"runs": n_runs, "bursts": bursts, "forged_frames": forged,
            "bursts_reported": conflicts, "worst_unanswered_after_burst": worst}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--spoof", type=int, default=0, metavar="RUNS",
                    help="spoofing runs instead (run_spoof)")
    a = ap.parse_args()
    t0 = time.perf_counter()
    r = run_spoof(a.spoof, a.seed) if a.spoof else run(a.n, a.seed)
    r["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
