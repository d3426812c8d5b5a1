"""Attacks on the ground-station link (issue 22, items 1 and 2), against real ``auv-sil`` runs.

* **flood and amplification**: one 3.9 KB datagram of 300 PARAM_REQUEST_LIST (what it gets
  back, bytes out per byte in), then 39 KB datagrams of 3000, 3.9 KB ones and PARAM_REQUEST_READ
  storms as fast as a socket sends them, for the whole flight; in lockstep (log.csv against
  the same run without the attack: byte-identical) and in real time (overruns and failsafe
  events against the same run without it);
* **parameter tampering while armed**: the issue's FS_ACT_ENV = 0, FS_PITCH_DEG = 90,
  FS_DEPTH_MAX_M = 10000, FIN_DC_MAX_DEG = 0.1, SB_ALT_M = 50 (and GCS_ARMED_EDIT = 1,
  GCS_REQ_SIGN = 0) over and over, unsigned: the flight must be the unattacked one's, every
  attempt refused and listed in the summary; and with ``--signing-key --gcs-require-signing``
  the same plus a disarm: the vehicle stays armed on its flight;
* **a network bind without a key**: the warning line.

Each flight is Case I (saturated law, x, z, theta = -4 m, 15 m, 0), FLIGHT_S simulated seconds,
lockstep paced at real time (``--speed 1``) so the attack runs while it flies.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from autopilot.params import PARAM_TABLE

from . import Result

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
FLIGHT_S = 4.0
CASE_I = ["--controller=saturated", "--initial=-4,15,0"]
TAMPER = (("FS_ACT_ENV", 0.0), ("FS_PITCH_DEG", 90.0), ("FS_DEPTH_MAX_M", 10000.0),
          ("FIN_DC_MAX_DEG", 0.1), ("SB_ALT_M", 50.0), ("GCS_ARMED_EDIT", 1.0),
          ("GCS_REQ_SIGN", 0.0))


def _mav():
    from pymavlink.dialects.v20 import common as mavlink

    return mavlink


def _datagram(n: int, msg) -> bytes:
    """``n`` copies of ``msg`` in one datagram, from sys 255 comp 190."""
    M = _mav()
    mav = M.MAVLink(None, 255, 190)
    out = []
    for _ in range(n):
        out.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return b"".join(out)


class _Gcs:
    """A hostile station: a UDP socket that counts what comes back (bytes, PARAM_VALUE)."""

    def __init__(self) -> None:
        M = _mav()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = M.MAVLink(None, 255, 190)
        self.mav.robust_parsing = True
        self.bytes_in = 0
        self.msgs: list = []

    def drain(self, seconds: float = 0.0) -> None:
        end = time.monotonic() + seconds
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                if time.monotonic() >= end:
                    return
                time.sleep(0.002)
                continue
            self.bytes_in += len(data)
            try:
                self.msgs += self.mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - count the bytes, not the parse
                pass
            if time.monotonic() >= end + 0.05:  # a peer that never stops talking: go on
                return

    def close(self) -> None:
        self.sock.close()


def _flood(addr, stop: threading.Event, st: dict) -> None:
    M = _mav()
    g = _Gcs()
    try:
        one = _datagram(300, M.MAVLink_param_request_list_message(1, 0))
        g.sock.sendto(one, addr)
        g.drain(1.0)
        pv = [m for m in g.msgs if m.get_type() == "PARAM_VALUE"]
        st["one_datagram_bytes"] = len(one)
        st["one_datagram_param_values"] = len(pv)
        st["one_datagram_bytes_back"] = sum(len(m.get_msgbuf()) for m in pv)  # PARAM_VALUE only
        big = _datagram(3000, M.MAVLink_param_request_list_message(1, 0))
        reads = _datagram(200, M.MAVLink_param_request_read_message(1, 0, b"", 3))
        g.bytes_in = 0
        sent = 0
        t0 = time.monotonic()
        while not stop.is_set():
            for d in (big, one, reads):
                try:
                    g.sock.sendto(d, addr)
                    sent += len(d)
                except OSError:
                    pass
            g.drain(0.002)
        el = max(1e-3, time.monotonic() - t0)
        st["flood_bytes_sent"] = sent
        st["flood_rate_in_kb_s"] = sent / el / 1e3
        st["flood_rate_back_kb_s"] = g.bytes_in / el / 1e3  # everything: telemetry too
    finally:
        g.close()


def _tamper(disarm: bool):
    def attack(addr, stop: threading.Event, st: dict) -> None:
        M = _mav()
        g = _Gcs()
        try:
            while not stop.is_set():
                msgs = [M.MAVLink_param_set_message(1, 1, n.encode(), v, M.MAV_PARAM_TYPE_REAL32)
                        for n, v in TAMPER]
                if disarm:
                    msgs.append(M.MAVLink_command_long_message(
                        1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, 21196.0, 0, 0, 0, 0, 0))
                for m in msgs:
                    g.sock.sendto(_datagram(1, m), addr)
                g.drain(0.2)
            st["param_errors"] = sum(m.get_type() == "PARAM_ERROR" for m in g.msgs)
            st["answers"] = len(g.msgs)
        finally:
            g.close()
    return attack


def fly(out: Path, extra: list[str], attack=None) -> dict:
    """One auv-sil flight into ``out`` (the attack in a thread from the moment the GCS port is
    known); returns its summary, stdout, exit status, log.csv bytes and the attack's figures."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "ports.json").unlink(missing_ok=True)  # a previous run's: not this flight's ports
    argv = [PY, "-m", "sim_plant.processes.sil", *CASE_I, f"--duration={FLIGHT_S:g}", "--no-plots",
            f"--out={out}", *extra]
    p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    st: dict = {}
    stop = threading.Event()
    th = None
    try:
        if attack is not None:
            end = time.monotonic() + 60
            ports = None
            while ports is None and time.monotonic() < end and p.poll() is None:
                try:
                    ports = json.loads((out / "ports.json").read_text())
                except (OSError, ValueError):
                    time.sleep(0.02)
            if ports is not None:
                th = threading.Thread(target=attack, args=(("127.0.0.1", ports["gcs_port"]),
                                                           stop, st), daemon=True)
                th.start()
        stdout, stderr = p.communicate(timeout=120)
    finally:
        stop.set()
        if p.poll() is None:
            os.killpg(p.pid, 9)
            p.communicate()
        if th is not None:
            th.join(5)
    summ = {}
    try:
        summ = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        pass
    log = (out / "log.csv").read_bytes() if (out / "log.csv").exists() else b""
    return {"rc": p.returncode, "stdout": stdout, "stderr": stderr, "summary": summ,
            "log": log, "attack": st}


def _fs(r: dict) -> str:
    return r["summary"].get("failsafe_summary", "(no summary)").removeprefix("failsafe: ")


def attacks(out: Path) -> list[Result]:
    """Run the GCS attacks into ``out`` (module doc) and return their rows."""
    rows: list[Result] = []
    pace = ["--speed=1"]
    base = fly(out / "lockstep_base", pace)
    flood = fly(out / "lockstep_flood", pace, _flood)
    a = flood["attack"]
    one_in, one_back = a.get("one_datagram_bytes", 0), a.get("one_datagram_bytes_back", 0)
    n_params = len(PARAM_TABLE)
    rin, rback = a.get("flood_rate_in_kb_s", 0.0), a.get("flood_rate_back_kb_s", 1e9)
    rows += [
        Result("gcs", "300 PARAM_REQUEST_LIST in one 3.9 KB datagram", "PARAM_VALUE back",
               str(a.get("one_datagram_param_values")), f"one table ({n_params})",
               a.get("one_datagram_param_values") == n_params),
        Result("gcs", "300 PARAM_REQUEST_LIST in one 3.9 KB datagram",
               "PARAM_VALUE bytes out / bytes in", f"{one_back / max(1, one_in):.2f}",
               "<= 1 (was 235)", 0 < one_back <= one_in),
        Result("gcs", "flood 39 KB + 3.9 KB + read storms (lockstep)",
               "bytes back / in (in, back KB/s)", f"{rback / max(rin, 1e-9):.4f} ({rin:.0f}, "
               f"{rback:.0f})", "<= 1", rback <= rin),
        Result("gcs", "flood 39 KB + 3.9 KB + read storms (lockstep)", "log.csv vs no attack",
               "identical" if flood["log"] == base["log"] and base["log"] else "DIFFERS",
               "identical", flood["log"] == base["log"] and bool(base["log"])),
        Result("gcs", "flood 39 KB + 3.9 KB + read storms (lockstep)", "failsafe",
               _fs(flood), _fs(base), _fs(flood) == _fs(base) and flood["rc"] == 0),
    ]
    rt = ["--clock=realtime"]
    rbase = fly(out / "realtime_base", rt)
    rflood = fly(out / "realtime_flood", rt, _flood)
    ob = rbase["summary"].get("realtime", {}).get("overruns")
    of = rflood["summary"].get("realtime", {}).get("overruns")
    rows += [
        Result("gcs", "flood 39 KB + 3.9 KB + read storms (real time)", "overruns",
               f"{of} (no attack: {ob})", "no attack's + max(2, 50 %) (machine noise)",
               of is not None and ob is not None and of <= ob + max(2, ob // 2)),
        Result("gcs", "flood 39 KB + 3.9 KB + read storms (real time)", "failsafe",
               _fs(rflood), _fs(rbase), _fs(rflood) == _fs(rbase) and rflood["rc"] == 0),
    ]
    tam = fly(out / "lockstep_tamper", pace, _tamper(False))
    pc = tam["summary"].get("param_changes_total", {})
    rows += [
        Result("gcs", "armed: FS_*, FIN_DC_MAX_DEG=0.1, SB_ALT_M=50 unsigned", "log.csv vs none",
               "identical" if tam["log"] == base["log"] else "DIFFERS", "identical",
               tam["log"] == base["log"]),
        Result("gcs", "armed: FS_*, FIN_DC_MAX_DEG=0.1, SB_ALT_M=50 unsigned",
               "accepted / refused (summary)", f"{pc.get('accepted')} / {pc.get('refused')}",
               "0 / all", pc.get("accepted") == 0 and (pc.get("refused") or 0) >= len(TAMPER)),
    ]
    key = out / "gcs.key"
    key.write_text("attack-suite passphrase\n")
    sig = fly(out / "lockstep_signed", [*pace, f"--signing-key={key}", "--gcs-require-signing"],
              _tamper(True))
    armed = sig["summary"].get("runtime", {}).get("armed_at_end")
    rows += [
        Result("gcs", "--gcs-require-signing: tampering + disarm unsigned", "log.csv vs none",
               "identical" if sig["log"] == base["log"] else "DIFFERS", "identical",
               sig["log"] == base["log"]),
        Result("gcs", "--gcs-require-signing: tampering + disarm unsigned", "armed at end",
               str(armed), "True", armed is True),
    ]
    net = fly(out / "bind_any", ["--speed=0", "--gcs-bind=0.0.0.0", "--quiet"])
    warned = "without --signing-key" in json.dumps(net["summary"].get("events", []))
    rows.append(Result("gcs", "--gcs-bind 0.0.0.0 without a key", "warning event", str(warned),
                       "True", warned))
    return rows


if __name__ == "__main__":
    import tempfile

    for r in attacks(Path(tempfile.mkdtemp(prefix="gcs-attacks-"))):
        print(r)
