"""Fuzzing of the autopilot's MAVLink inputs (both ports) over UDP: valid-CRC frames of random
messages with random fields, bit flips, truncations, random bytes. 3000 inputs here; the longer
run is ``python tools/fuzz_links.py --n 100000``."""

from __future__ import annotations

import importlib.util
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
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
