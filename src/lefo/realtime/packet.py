"""The haptic packet: a compact, versioned, checksummed and authenticated binary datagram.

Layout (little-endian, ``struct`` format ``<4sBBHIIIQ9fI16s``, 84 bytes)::

    offset size field
         0    4 magic      b"LeFo"
         4    1 version    PACKET_VERSION (2)
         5    1 side       0 = human (operator), 1 = robot (remote)
         6    2 flags      bit 0 FLAG_BYE (the sender is stopping), bit 1 FLAG_DUPLICATE
                           (a copy sent by the impairment stage: for statistics only)
         8    4 session    the session id both endpoints were given (uint32)
        12    4 counter    the sender's datagram counter: +1 for every datagram it sends,
                           copies and BYE included (uint32; the replay window's key)
        16    4 sequence   the sender's row number t (uint32)
        20    8 time_us    the sender's clock when sent, µs (uint64)
        28   36 features   position xyz (m), velocity xyz (m/s), force xyz (N), float32
        64    4 crc32      zlib.crc32 of bytes 0 … 63 (catches accidents)
        68   16 tag        HMAC-SHA-256 of bytes 0 … 67 under the session key, truncated to
                           its first 16 bytes (128 bits, as RFC 2104 § 5 allows); all zero
                           when the session runs without a key

:func:`decode_into` checks, in order, the length, magic, version and checksum (accidents:
``malformed``), then the tag (``unauthenticated``: compared in constant time with
:func:`hmac.compare_digest`; only with a key), the session id (``wrong_session``), the side
and the values,
and returns a status code (never raises on bad bytes), writing the features into a
preallocated buffer. A :class:`ReplayWindow` per receiver then rejects a datagram whose
counter it has already seen or that is older than its window (``replayed``): a captured
datagram sent again is never used, while the impairment stage's own duplicates (new
counters) still are counted as duplicates. Nothing is allocated per packet on the receive
path except the ``struct`` tuple and the digest's bytes.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import os
import secrets
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..features import N_FEATURES, SIDES

__all__ = [
    "PACKET_FORMAT", "PACKET_SIZE", "PACKET_VERSION", "MAGIC", "FLAG_BYE", "FLAG_DUPLICATE", "TAG_SIZE",
    "KEY_SIZE", "KEY_ENV", "OK", "TRUNCATED", "BAD_MAGIC", "BAD_VERSION", "BAD_CRC", "BAD_MAC", "WRONG_SESSION",
    "BAD_SIDE", "BAD_VALUE", "STATUS_NAMES", "MALFORMED", "REJECTED", "encode_into", "encode", "decode_into",
    "new_key", "new_session_id", "read_key", "write_key", "ReplayWindow", "PacketStats",
]

MAGIC = b"LeFo"
PACKET_VERSION = 2
FLAG_BYE = 1
FLAG_DUPLICATE = 2
TAG_SIZE = 16   # bytes of the HMAC-SHA-256 kept (128 bits)
KEY_SIZE = 32   # bytes of a generated session key (256 bits)
KEY_ENV = "LEFO_SESSION_KEY"  # a session key as 64 hex digits, for endpoints on two hosts
_BODY = struct.Struct("<4sBBHIIIQ9f")
_CRC = struct.Struct("<I")
PACKET_FORMAT = "<4sBBHIIIQ9fI16s"
_MACED = _BODY.size + _CRC.size           # bytes covered by the tag (68)
PACKET_SIZE = _MACED + TAG_SIZE           # 84 bytes
_SIDE_CODE = {side: i for i, side in enumerate(SIDES)}
_ZERO_TAG = bytes(TAG_SIZE)

#: decode_into results (and the replay window's).
OK, TRUNCATED, BAD_MAGIC, BAD_VERSION, BAD_CRC, BAD_MAC, WRONG_SESSION, BAD_SIDE, BAD_VALUE = range(9)
STATUS_NAMES = ("ok", "truncated", "bad_magic", "bad_version", "bad_crc", "unauthenticated", "wrong_session",
                "bad_side", "bad_value")
#: accidents (damaged or foreign bytes) and refusals (well-formed datagrams not from the peer).
MALFORMED = ("truncated", "bad_magic", "bad_version", "bad_crc", "bad_side", "bad_value")
REJECTED = ("unauthenticated", "wrong_session", "replayed", "wrong_source")

assert struct.calcsize(PACKET_FORMAT) == PACKET_SIZE


def _tag(key: bytes, view: memoryview) -> bytes:
    return hmac.digest(key, view, hashlib.sha256)[:TAG_SIZE]


def encode_into(buf: bytearray, side: str, seq: int, time_us: int, features: np.ndarray, flags: int = 0, *,
                session: int = 0, counter: int = 0, key: bytes | None = None) -> None:
    """Write one packet into ``buf`` (a bytearray of PACKET_SIZE bytes); tagged when ``key`` is given."""
    f = features
    _BODY.pack_into(buf, 0, MAGIC, PACKET_VERSION, _SIDE_CODE[side], flags, session & 0xFFFFFFFF,
                    counter & 0xFFFFFFFF, seq & 0xFFFFFFFF, time_us & 0xFFFFFFFFFFFFFFFF,
                    f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8])
    view = memoryview(buf)
    _CRC.pack_into(buf, _BODY.size, zlib.crc32(view[:_BODY.size]))
    buf[_MACED:PACKET_SIZE] = _ZERO_TAG if key is None else _tag(key, view[:_MACED])


def encode(side: str, seq: int, time_us: int, features: np.ndarray, flags: int = 0, *, session: int = 0,
           counter: int = 0, key: bytes | None = None) -> bytes:
    """One packet as bytes (allocates; for tests and tools)."""
    buf = bytearray(PACKET_SIZE)
    encode_into(buf, side, seq, time_us, np.asarray(features, dtype=np.float64), flags, session=session,
                counter=counter, key=key)
    return bytes(buf)


def decode_into(data: bytes | bytearray | memoryview, nbytes: int, expect_side: str, out: np.ndarray, *,
                session: int = 0, key: bytes | None = None) -> tuple[int, int, int, int, int]:
    """Check and unpack the first ``nbytes`` of ``data``.

    Returns ``(status, seq, time_us, flags, counter)``; on ``OK`` the nine features are in
    ``out`` (float64, (9,)). With a ``key`` the tag must match (else BAD_MAC); the session id
    must be ``session`` (else WRONG_SESSION; without a key this only catches accidents). Non-finite
    features give BAD_VALUE. Nothing is written to ``out`` for a rejected packet.
    """
    if nbytes != PACKET_SIZE:
        return TRUNCATED, 0, 0, 0, 0
    view = memoryview(data)[:nbytes]
    if view[:4] != MAGIC:
        return BAD_MAGIC, 0, 0, 0, 0
    if view[4] != PACKET_VERSION:
        return BAD_VERSION, 0, 0, 0, 0
    (crc,) = _CRC.unpack_from(view, _BODY.size)
    if zlib.crc32(view[:_BODY.size]) != crc:
        return BAD_CRC, 0, 0, 0, 0
    if key is not None and not hmac.compare_digest(_tag(key, view[:_MACED]), view[_MACED:PACKET_SIZE]):
        return BAD_MAC, 0, 0, 0, 0
    fields = _BODY.unpack_from(view, 0)
    if fields[4] != session:  # checked with or without a key: a stale datagram of another session
        return WRONG_SESSION, 0, 0, 0, 0
    if fields[2] != _SIDE_CODE[expect_side]:
        return BAD_SIDE, 0, 0, 0, 0
    values = fields[8:8 + N_FEATURES]
    for v in values:
        if not math.isfinite(v):
            return BAD_VALUE, 0, 0, 0, 0
    out[:] = values
    return OK, fields[6], fields[7], fields[3], fields[5]


def new_key() -> bytes:
    """A fresh random session key (256 bits from :mod:`secrets`)."""
    return secrets.token_bytes(KEY_SIZE)


def new_session_id() -> int:
    """A fresh random session id (uint32, never 0, so an unset id never matches)."""
    return secrets.randbelow(0xFFFFFFFF) + 1


def _parse_key(text: str, where: str) -> bytes:
    try:
        key = bytes.fromhex(text.strip())
    except ValueError:
        raise ConfigError(f"{where}: a session key must be hex digits (e.g. from `python -c \"import secrets; "
                          f"print(secrets.token_hex(32))\"`); got {len(text.strip())} characters that are not") from None
    if len(key) < 16:
        raise ConfigError(f"{where}: a session key must be at least 16 bytes (32 hex digits); got {len(key)} bytes")
    return key


def read_key(path: str | os.PathLike | None = None) -> bytes | None:
    """The session key from ``path`` (a file of hex digits), else from ``$LEFO_SESSION_KEY``, else None."""
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text(encoding="ascii")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"cannot read the session key file {p}: {exc}") from None
        return _parse_key(text, f"key file {p}")
    text = os.environ.get(KEY_ENV)
    return None if not text else _parse_key(text, f"${KEY_ENV}")


def write_key(path: str | os.PathLike, key: bytes) -> Path:
    """Write ``key`` as hex to a new file readable by its owner only (mode 0600)."""
    p = Path(path)
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as fh:
        fh.write(key.hex() + "\n")
    return p


class ReplayWindow:
    """Anti-replay window over the sender's datagram counter (as IPsec's, RFC 4303 § 3.4.3).

    A counter is accepted once: a repeat, or one ``size`` or more below the highest seen,
    is refused. Slot ``c % size`` remembers the last counter accepted there; within the
    window every counter has its own slot. No allocation per call.
    """

    def __init__(self, size: int = 4096) -> None:
        self.size = int(size)
        self.seen = np.full(self.size, -1, dtype=np.int64)
        self.highest = -1

    def accept(self, counter: int) -> bool:
        """True (and remembered) for a fresh counter; False for a replayed or too-old one."""
        if counter <= self.highest - self.size:
            return False
        slot = counter % self.size
        if self.seen[slot] == counter:
            return False
        self.seen[slot] = counter
        if counter > self.highest:
            self.highest = counter
        return True


@dataclass
class PacketStats:
    """Receive-side counters of one endpoint (ints only; updated without allocation)."""

    received: int = 0      # authentic, well-formed packets taken off the socket
    used: int = 0          # accepted into the predictor (on time, late or early)
    on_time: int = 0       # arrived before the row's deadline
    late: int = 0          # arrived after it but still used to resynchronise the window
    duplicate: int = 0     # a copy of a row already received
    stale: int = 0         # older than anything still useful (or too far ahead)
    reordered: int = 0     # came after a packet with a higher sequence number
    bye: int = 0           # the peer said it stops
    malformed: dict[str, int] = field(default_factory=lambda: {name: 0 for name in MALFORMED})
    rejected: dict[str, int] = field(default_factory=lambda: {name: 0 for name in REJECTED})
    highest_seq: int = -1

    @property
    def malformed_total(self) -> int:
        return sum(self.malformed.values())

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def count(self, status: int) -> None:
        """Count one datagram that :func:`decode_into` refused."""
        name = STATUS_NAMES[status]
        if name in self.rejected:
            self.rejected[name] += 1
        else:
            self.malformed[name] += 1

    def to_json(self) -> dict:
        return {"received": self.received, "used": self.used, "on_time": self.on_time, "late": self.late,
                "duplicate": self.duplicate, "stale": self.stale, "reordered": self.reordered,
                "malformed": dict(self.malformed), "malformed_total": self.malformed_total,
                "rejected": dict(self.rejected), "rejected_total": self.rejected_total, "bye": self.bye}
