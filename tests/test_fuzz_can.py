"""Fuzzing of the CAN input paths (20000 frames here; ``python tools/fuzz_can.py --n 1000000``
for the longer run): no exception, no non-finite angle, refusals counted by reason."""

from __future__ import annotations

import importlib.util
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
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
