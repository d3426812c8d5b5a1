"""This machine's addresses on the network, for the tests of a ground station on another host."""

from __future__ import annotations

import ipaddress
import socket
import subprocess

from tests.support.require import missing

__all__ = ["host_addresses", "host_address"]


def host_addresses() -> list[str]:
    """This machine's IPv4 addresses other than loopback."""
    found: list[str] = []
    try:
        found.append(socket.gethostbyname(socket.gethostname()))
    except OSError:
        pass
    try:
        out = subprocess.run(["ip", "-4", "-o", "addr"], capture_output=True, text=True,
                             timeout=5).stdout
        for line in out.splitlines():
            f = line.split()
            if "inet" in f:
                found.append(f[f.index("inet") + 1].split("/")[0])
    except (OSError, subprocess.SubprocessError):
        pass
    good = []
    for a in found:
        try:
            ip = ipaddress.IPv4Address(a)
        except ValueError:
            continue
        if not (ip.is_loopback or ip.is_unspecified or ip.is_link_local) and a not in good:
            good.append(a)
    return good


def host_address() -> str:
    addrs = host_addresses()
    if not addrs:
        missing("this machine has no non-loopback IPv4 address (ip -4 addr): cannot test a GCS "
                "on the network")
    return addrs[0]
