"""Fuzzing of the CAN input paths (20000 frames here; ``python tools/fuzz_can.py --n 1000000``
for the longer run): no exception, no non-finite angle, refusals counted by reason."""

from __future__ import annotations

import importlib.util
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("fuzz_can", ROOT / "tools" / "fuzz_can.py")
fuzz_can = importlib.util.module_from_spec(spec)
spec.loader.exec_module(fuzz_can)


def test_fuzzed_can_frames_never_crash_or_nan() -> None:
    r = fuzz_can.run(20000, seed=3)
    print(r)
    assert r["frames"] == 20000 and r["accepted"] > 100
    reasons = r["reasons_autopilot"]
    # the fuzzer reached past the checksum (range / counter checks) and the early checks
    for k in ("bad_crc", "unknown_id", "wrong_length", "extended_id"):
        assert reasons.get(k, 0) > 0, (k, reasons)
    assert reasons.get("out_of_range", 0) + reasons.get("stale_counter", 0) \
        + reasons.get("repeated_counter", 0) + reasons.get("reserved_bits", 0) > 0


def test_spoofed_streams_never_lock_out_the_genuine_sender() -> None:
    """Random bursts of forged FIN_CMD / FIN_STATUS frames interleaved with the genuine lockstep
    stream (tools/fuzz_can.py run_spoof): after each burst at most 4 genuine commands go
    unanswered, then all are; every burst that is not a harmless copy is reported."""
    r = fuzz_can.run_spoof(150, seed=5)
    print(r)
    assert r["bursts"] >= 150 and r["forged_frames"] > 300
    assert r["bursts_reported"] > 0.8 * r["bursts"]
    assert r["worst_unanswered_after_burst"] <= fuzz_can.MAX_LOCKOUT
