"""MAVLink signing of the ground-station link (a part of :mod:`.gcs_port`): the key file, the
endpoint's signing set up, and the refused packets counted by source.

Signing (optional, ``--signing-key FILE``): outgoing packets are signed and every unsigned or
badly signed packet is refused (counted as bad_signature, and per source: UDP address and the
header's system/component) before it is looked at; its sender is not a peer and gets nothing.
The count is in SYS_STATUS errors_count4, NAMED_VALUE_INT SIG_REFUSE and summary.json
(``link.gcs.signing_refused``); a STATUSTEXT to the signed GCS at most every
:data:`SIGNING_TEXT_S` s names the source. GCS_REQ_SIGN = 1 refuses every unsigned command
(PARAM_SET, COMMAND_LONG/INT, SET_MODE, mission writes: :data:`.gcs_commands.COMMAND_IDS`) with
a refusal reply (:mod:`.gcs_commands`); without a key that makes the link read-only.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path as FsPath

from .mavlink_codec import BadInput, mavlink

__all__ = ["GcsSigning", "load_signing_key", "sign_link", "SIGNING_TEXT_S",
           "MAX_REFUSED_SOURCES"]

#: a STATUSTEXT on refused unsigned packets at most this often [s]
SIGNING_TEXT_S = 5.0
MAX_REFUSED_SOURCES = 16


def load_signing_key(path: str) -> bytes:
    """A 32-byte key from a file: 32 raw bytes, 64 hex digits, or a passphrase (SHA-256 of it,
    as MAVProxy's ``signing setup PASSPHRASE``)."""
    raw = FsPath(path).read_bytes()
    if len(raw) == 32:
        return raw
    text = raw.decode("utf-8", "replace").strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    if not text:
        raise ValueError(f"signing key file {path} is empty")
    return hashlib.sha256(text.encode()).digest()


def sign_link(mav, signing_key: bytes) -> None:
    """Sign what ``mav`` (the endpoint's pymavlink MAVLink object) sends with ``signing_key``
    and refuse every unsigned packet it receives (pymavlink's own signing, link id 0)."""
    s = mav.signing
    s.secret_key = signing_key
    s.sign_outgoing = True
    s.link_id = 0
    # 10 us units since 2015-01-01 (MAVLink signing timestamp)
    s.timestamp = int((time.time() - 1420070400) * 1e5)
    s.allow_unsigned_callback = lambda _mav, _msgid: False


class GcsSigning:
    """The refused packets of a signed ground-station port, by source
    (a part of :class:`.gcs_port.GcsPort`, which holds the state these methods use: the
    endpoint ``ep``, the callbacks ``cmd``, ``status``, and the counters it sets up)."""

    def _refused(self, n: int, addr, src) -> None:
        host = f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) else str(addr)
        key = f"{host} sys {src[0]} comp {src[1]}" if src else host
        if key not in self.signing_refused and len(self.signing_refused) >= MAX_REFUSED_SOURCES:
            key = "other"
        self.signing_refused[key] = self.signing_refused.get(key, 0) + n
        total = self.ep.decoder.counts[BadInput.BAD_SIGNATURE]
        self.statustext(mavlink.MAV_SEVERITY_WARNING,
                        f"signing: {total} unsigned/bad-signature packets refused, "
                        f"last from {key}", key="signing", min_interval=SIGNING_TEXT_S)
