"""Fuzzing of the autopilot's MAVLink inputs (both ports) over UDP: valid-CRC frames of random
messages with random fields, bit flips, truncations, random bytes. 3000 inputs here; the longer
run is ``python tools/fuzz_links.py --n 100000``."""

from __future__ import annotations

import importlib.util
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("fuzz_links", ROOT / "tools" / "fuzz_links.py")
fuzz_links = importlib.util.module_from_spec(spec)
spec.loader.exec_module(fuzz_links)


def test_fuzzed_mavlink_inputs_never_crash_hang_or_nan(tmp_path) -> None:
    r = fuzz_links.run(3000, seed=7, out=tmp_path)
    print(r)
    assert r["fuzz_inputs"] == 3000 and r["samples_answered"] >= 600
    assert r["finite"] is True
    bad = r["bad_counted_plant_port"]
    # the fuzzer got past the parser (valid frames of other messages) and was also refused by it
    assert bad["unexpected"] > 100 and bad["bad_crc"] > 50 and bad["truncated"] > 50
    assert sum(r["bad_counted_gcs_port"].values()) > 100
    # spoofing: foreign ids, forged time jumps and replays never locked the genuine plant out
    # (every sample answered, above) and every one of them was refused and counted
    sp = r["spoofs_sent"]
    assert sp["foreign_ids"] > 50 and sp["time_jump"] > 30 and sp["replay"] > 30, sp
    assert r["foreign_refused"] >= sp["foreign_ids"]
    tj = r["time_jumps"]
    # (a replay less than TIME_JUMP_S behind is stale, not a candidate: issue #22 item 10)
    assert tj["resyncs"] == 0 and (tj["candidates_dropped"] + tj["stale_dropped"]
                                   >= sp["time_jump"] + sp["replay"]), tj
    assert tj["detected"] >= sp["time_jump"]


def test_fuzzed_and_spoofed_signed_plant_link(tmp_path) -> None:
    """The signed plant link: the spoofs are unsigned, signed with another key or replayed
    signed bytes; all refused by the signature check, the genuine plant always answered."""
    r = fuzz_links.run(600, seed=11, out=tmp_path, signed=True)
    print(r)
    assert r["samples_answered"] >= 120 and r["finite"] is True
    sp, sg = r["spoofs_sent"], r["signing"]
    assert sp["wrong_key"] > 10 and sp["replay"] > 10, sp
    assert sg["replayed"] >= sp["replay"] and sg["bad_signature"] >= sp["wrong_key"], sg
    assert sg["unsigned"] >= sp["foreign_ids"] + sp["time_jump"], sg
    assert r["time_jumps"]["detected"] == 0  # nothing unauthenticated reached the time check
    assert r["bad_counted_plant_port"]["bad_signature"] == sum(
        sg[k] for k in ("unsigned", "bad_signature", "replayed"))
