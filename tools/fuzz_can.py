#!/usr/bin/env python3
"""Fuzz the CAN input paths: the autopilot's servo link (FIN_STATUS / FIN_HEARTBEAT decoding,
counters, and the failsafe supervisor fed from it), and the servo's command path (FIN_CMD decoding into the servo model).

Inputs: frames with random ids (the protocol's and others), lengths, flags (extended, remote,
error, FD) and bytes; and *valid* frames (right id, length and CRC-8, random signal bits and
counters) so the fuzzer gets past the checksum into the range and counter checks. After every
frame: nothing raised, every accepted angle is finite and within +-180 deg, the servo model's
state is finite, and the command the autopilot would send is finite.

    python tools/fuzz_can.py --n 1000000       # the longer run; CI runs 20000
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
from sim_plant.servo_node import ServoConfig, ServoModel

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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    t0 = time.perf_counter()
    r = run(a.n, a.seed)
    r["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
