"""Signing on the GCS link, as clients see it (docs/gcs.md, "Signing"): with ``--signing-key``
a client without the key (or with a wrong one) gets nothing back and is not a peer; its packets
are refused and counted per source (UDP address, header system/component): SYS_STATUS
errors_count4, NAMED_VALUE_INT SIG_REFUSE, a STATUSTEXT to the signed GCS (at most every 5 s),
summary.json ``link.gcs.signing_refused``. A keyless client at a ``--gcs-target`` address reads
the signed telemetry (pymavlink without a key does not check signatures), SIG_REFUSE included.
pymavlink clients against auv-sil paced at real time."""

from __future__ import annotations

import json
import socket
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from tests.support.sil_util import CASE_I, PY, Procs, recv_match, wait_file

KEY = bytes(range(32))
WRONG = bytes(range(1, 33))


def _v2(c, sysid: int = 255):
    """A pymavlink connection speaking MAVLink 2 whatever dialect mavutil loaded (only
    MAVLink 2 frames carry a signature)."""
    c.mav = M.MAVLink(c, srcSystem=sysid, srcComponent=190)
    c.mav.robust_parsing = True
    return c


def _client(port: int, key: bytes | None, sysid: int):
    c = _v2(mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                       source_component=190), sysid)
    if key is not None:
        c.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda *_: False,
                        link_id=1)
    return c


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _poke(c, n: int = 3) -> None:
    for _ in range(n):
        c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        c.mav.param_request_read_send(1, 1, b"GUID_K1", -1)
        time.sleep(0.05)


def test_signing_refusals(tmp_path):
    keyfile = tmp_path / "key.hex"
    keyfile.write_text(KEY.hex() + "\n")
    out = tmp_path / "sil"
    tport = _free_port()
    watcher = _v2(mavutil.mavlink_connection(f"udpin:127.0.0.1:{tport}"))  # keyless, a target
    procs = Procs()
    clients = []
    try:
        p = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=14", "--speed=1",
                         "--no-plots", f"--signing-key={keyfile}",
                         f"--gcs-target=127.0.0.1:{tport}", f"--out={out}"])
        gport = wait_file(out / "ports.json", proc=p)["gcs_port"]
        signed = _client(gport, KEY, 255)
        clients.append(signed)
        _poke(signed, 1)
        assert recv_match(signed, "PARAM_VALUE", cond=lambda m: m.param_id == "GUID_K1") \
            is not None, "the signed client is answered"
        plain = _client(gport, None, 250)
        wrong = _client(gport, WRONG, 251)
        clients += [plain, wrong]
        for c in (plain, wrong):
            _poke(c)
        for c in (plain, wrong):  # nothing comes back to them
            assert recv_match(c, None, timeout=1.5) is None
        # the signed GCS is told, with the source, at most every 5 s
        texts = []
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            m = signed.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
            if m is not None:
                texts.append(m.text)
        joined = "".join(texts)  # (chunks of 50 characters)
        assert joined.count("signing: ") == 1, texts  # rate-limited (key "signing", 5 s)
        assert "refused, last from 127.0.0.1:" in joined, texts
        # the counts in telemetry: SIG_REFUSE and SYS_STATUS errors_count4 (>= 12: 6 packets
        # from each of the two)
        nv = recv_match(signed, "NAMED_VALUE_INT", cond=lambda m: m.name == "SIG_REFUSE")
        assert nv is not None and nv.value >= 12, nv
        ss = recv_match(signed, "SYS_STATUS")
        assert ss.errors_count4 >= 12
        # a keyless client that is a --gcs-target reads the signed telemetry and the count
        nv = recv_match(watcher, "NAMED_VALUE_INT",
                        cond=lambda m: m.name == "SIG_REFUSE" and m.value >= 12)
        assert nv is not None
        hb = recv_match(watcher, "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 1)
        assert hb is not None and hb.get_msgbuf()[2] & 1  # signed (not verified: no key)
        assert p.wait(60) == 0, p.communicate()
    finally:
        for c in clients:
            c.close()
        watcher.close()
        procs.close()
    s = json.loads((out / "autopilot" / "summary.json").read_text())
    g = s["link"]["gcs"]
    refused = g["signing_refused"]
    assert s["runtime"]["signing"] is True
    by_sys = {}
    for src, n in refused.items():
        host, _, rest = src.partition(" sys ")
        assert host.startswith("127.0.0.1:"), src
        by_sys[int(rest.split()[0])] = by_sys.get(int(rest.split()[0]), 0) + n
    assert by_sys.get(250, 0) >= 6 and by_sys.get(251, 0) >= 6, refused
    assert 255 not in by_sys
    assert sum(refused.values()) == g["bad"]["bad_signature"]
    ev = [e["text"] for e in s["events"] if e["text"].startswith("signing: ")]
    assert len(ev) == 1 and "refused, last from 127.0.0.1:" in ev[0], ev  # the event log too
