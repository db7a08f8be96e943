"""The haptic packet: a compact, versioned, checksummed and authenticated binary datagram that
carries the transport's header (:mod:`lefo.network.transport`).

Layout (little-endian), version 3: a 40-byte header, the features for a packet that carries a
row (``DATA`` or ``RESEND``: 132 bytes in all; ``struct`` format ``<4sBBHIIIQBxxxii9dI16s``) or
none for a header-only one (``KEEPALIVE``, ``ACK``, and the BYE: 60 bytes, ``<4sBBHIIIQBxxxiiI16s``)::

    offset size field
         0    4 magic      b"LeFo"
         4    1 version    PACKET_VERSION (3)
         5    1 side       0 = human (operator), 1 = robot (remote)
         6    2 flags      bit 0 FLAG_BYE (the sender is stopping), bit 1 FLAG_DUPLICATE
                           (a copy sent by the impairment stage: for statistics only)
         8    4 session    the session id both endpoints were given (uint32)
        12    4 counter    the sender's datagram counter: +1 for every datagram it sends,
                           copies and BYE included (uint32; the replay window's key)
        16    4 sequence   the packet's slot: the sender's tick t (uint32)
        20    8 time_us    the sender's clock when sent, µs (uint64)
        28    1 kind       the transport's packet kind: DATA 1, RESEND 2, KEEPALIVE 3, ACK 4
        29    3 (zero)
        32    4 update     the sender's newest update index u (int32; −1: none yet)
        36    4 ack        the newest update the sender holds of the other direction (int32)
        40   72 features   data kinds only: position xyz (m), velocity xyz (m/s), force xyz (N),
                           float64 (the rows the simulator's loop exchanges, unrounded)
     40/112   4 crc32      zlib.crc32 of every byte before it (catches accidents)
     44/116  16 tag        HMAC-SHA-256 of every byte before it under the session key, truncated
                           to its first 16 bytes (128 bits, as RFC 2104 § 5 allows); all zero
                           when the session runs without a key

A version-2 datagram (84 bytes: float32 features, no transport header) has neither length: ``truncated``.
:func:`decode_into` checks, in order, the length, magic, version, checksum (accidents:
``malformed``), then the tag (``unauthenticated``: compared in constant time with
:func:`hmac.compare_digest`; only with a key), the session id (``wrong_session``), the side,
the kind against the length (``bad_kind``) and the values,
and returns the status and the header's fields (never raises on bad bytes), writing the
features into a preallocated buffer. A :class:`ReplayWindow` per receiver then rejects a datagram
whose counter it has already seen or that is older than its window (``replayed``): a captured
datagram sent again is never used, while the impairment stage's own duplicates (new counters)
still are counted as duplicates. Nothing is allocated per packet on the receive path except
the ``struct`` tuple and the digest's bytes.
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
from ..features import SIDES
from ..network.transport import ACK, DATA, KEEPALIVE, RESEND

__all__ = [
    "PACKET_FORMAT", "HEADER_FORMAT", "PACKET_SIZE", "HEADER_PACKET_SIZE", "PACKET_VERSION", "DATA_KINDS", "MAGIC", "FLAG_BYE", "FLAG_DUPLICATE", "TAG_SIZE",
    "KEY_SIZE", "KEY_ENV", "OK", "TRUNCATED", "BAD_MAGIC", "BAD_VERSION", "BAD_CRC", "BAD_MAC", "WRONG_SESSION",
    "BAD_SIDE", "BAD_VALUE", "BAD_KIND", "DATA", "RESEND", "KEEPALIVE", "ACK", "STATUS_NAMES", "MALFORMED", "REJECTED", "encode_into", "encode", "decode_into",
    "new_key", "new_session_id", "read_key", "write_key", "ReplayWindow", "PacketStats",
]

MAGIC = b"LeFo"
PACKET_VERSION = 3
FLAG_BYE = 1
FLAG_DUPLICATE = 2
TAG_SIZE = 16   # bytes of the HMAC-SHA-256 kept (128 bits)
KEY_SIZE = 32   # bytes of a generated session key (256 bits)
KEY_ENV = "LEFO_SESSION_KEY"  # a session key as 64 hex digits, for endpoints on two hosts
_HEAD = struct.Struct("<4sBBHIIIQBxxxii")
_FEAT = struct.Struct("<9d")
_CRC = struct.Struct("<I")
PACKET_FORMAT = "<4sBBHIIIQBxxxii9dI16s"
HEADER_FORMAT = "<4sBBHIIIQBxxxiiI16s"
PACKET_SIZE = _HEAD.size + _FEAT.size + _CRC.size + TAG_SIZE   # 132 bytes: a row
HEADER_PACKET_SIZE = _HEAD.size + _CRC.size + TAG_SIZE          # 60 bytes: header only
#: the kinds that carry a row (the others are header only)
DATA_KINDS = (DATA, RESEND)
_SIDE_CODE = {side: i for i, side in enumerate(SIDES)}
_ZERO_TAG = bytes(TAG_SIZE)

#: decode_into results (and the replay window's).
OK, TRUNCATED, BAD_MAGIC, BAD_VERSION, BAD_CRC, BAD_MAC, WRONG_SESSION, BAD_SIDE, BAD_VALUE, BAD_KIND = range(10)
STATUS_NAMES = ("ok", "truncated", "bad_magic", "bad_version", "bad_crc", "unauthenticated", "wrong_session",
                "bad_side", "bad_value", "bad_kind")
#: accidents (damaged or foreign bytes) and refusals (well-formed datagrams not from the peer).
MALFORMED = ("truncated", "bad_magic", "bad_version", "bad_crc", "bad_side", "bad_value", "bad_kind")
REJECTED = ("unauthenticated", "wrong_session", "replayed", "wrong_source")
_NONE_FIELDS = (0, 0, 0, 0, 0, -1, -1)

assert struct.calcsize(PACKET_FORMAT) == PACKET_SIZE and struct.calcsize(HEADER_FORMAT) == HEADER_PACKET_SIZE


def _int32(v: int) -> int:
    """``v`` wrapped into int32 (slot indices wrap as the uint32 sequence number does)."""
    return ((int(v) + 0x80000000) & 0xFFFFFFFF) - 0x80000000


def _tag(key: bytes, view: memoryview) -> bytes:
    return hmac.digest(key, view, hashlib.sha256)[:TAG_SIZE]


def encode_into(buf: bytearray, side: str, seq: int, time_us: int, features: np.ndarray | None, flags: int = 0, *,
                session: int = 0, counter: int = 0, key: bytes | None = None, kind: int = DATA,
                update: int | None = None, ack: int = -1) -> int:
    """Write one packet into ``buf`` (a bytearray of at least PACKET_SIZE bytes); returns its length.

    ``kind`` DATA / RESEND carry ``features`` (9,); KEEPALIVE / ACK are header only (``features``
    ignored). ``update`` defaults to ``seq`` (a row is its own newest update). Tagged when ``key``
    is given."""
    if kind not in (DATA, RESEND, KEEPALIVE, ACK):
        raise ConfigError(f"packet kind must be DATA, RESEND, KEEPALIVE or ACK (1-4); got {kind!r}")
    _HEAD.pack_into(buf, 0, MAGIC, PACKET_VERSION, _SIDE_CODE[side], flags, session & 0xFFFFFFFF,
                    counter & 0xFFFFFFFF, seq & 0xFFFFFFFF, time_us & 0xFFFFFFFFFFFFFFFF, kind,
                    _int32(seq if update is None else update), _int32(ack))
    end = _HEAD.size
    if kind in DATA_KINDS:
        f = features
        _FEAT.pack_into(buf, end, f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8])
        end += _FEAT.size
    view = memoryview(buf)
    _CRC.pack_into(buf, end, zlib.crc32(view[:end]))
    end += _CRC.size
    buf[end:end + TAG_SIZE] = _ZERO_TAG if key is None else _tag(key, view[:end])
    return end + TAG_SIZE


def encode(side: str, seq: int, time_us: int, features: np.ndarray | None, flags: int = 0, *, session: int = 0,
           counter: int = 0, key: bytes | None = None, kind: int = DATA, update: int | None = None,
           ack: int = -1) -> bytes:
    """One packet as bytes (allocates; for tests and tools)."""
    buf = bytearray(PACKET_SIZE)
    feats = None if features is None else np.asarray(features, dtype=np.float64)
    size = encode_into(buf, side, seq, time_us, feats, flags, session=session, counter=counter, key=key, kind=kind,
                       update=update, ack=ack)
    return bytes(buf[:size])


def decode_into(data: bytes | bytearray | memoryview, nbytes: int, expect_side: str, out: np.ndarray, *,
                session: int = 0, key: bytes | None = None) -> tuple[int, int, int, int, int, int, int, int]:
    """Check and unpack the first ``nbytes`` of ``data``.

    Returns ``(status, seq, time_us, flags, counter, kind, update, ack)``; on ``OK`` with a data
    kind the nine features are in ``out`` (float64, (9,)). With a ``key`` the tag must match (else
    BAD_MAC); the session id must be ``session`` (else WRONG_SESSION; without a key this only
    catches accidents). A kind that does not match the length gives BAD_KIND, non-finite
    features BAD_VALUE. Nothing is written to ``out`` for a rejected packet.
    """
    if nbytes != PACKET_SIZE and nbytes != HEADER_PACKET_SIZE:
        return (TRUNCATED, *_NONE_FIELDS)
    view = memoryview(data)[:nbytes]
    if view[:4] != MAGIC:
        return (BAD_MAGIC, *_NONE_FIELDS)
    if view[4] != PACKET_VERSION:
        return (BAD_VERSION, *_NONE_FIELDS)
    body = nbytes - TAG_SIZE - _CRC.size
    (crc,) = _CRC.unpack_from(view, body)
    if zlib.crc32(view[:body]) != crc:
        return (BAD_CRC, *_NONE_FIELDS)
    maced = body + _CRC.size
    if key is not None and not hmac.compare_digest(_tag(key, view[:maced]), view[maced:nbytes]):
        return (BAD_MAC, *_NONE_FIELDS)
    fields = _HEAD.unpack_from(view, 0)
    if fields[4] != session:  # checked with or without a key: a stale datagram of another session
        return (WRONG_SESSION, *_NONE_FIELDS)
    if fields[2] != _SIDE_CODE[expect_side]:
        return (BAD_SIDE, *_NONE_FIELDS)
    kind = fields[8]
    carries = nbytes == PACKET_SIZE
    if kind not in (DATA, RESEND, KEEPALIVE, ACK) or (kind in DATA_KINDS) != carries:
        return (BAD_KIND, *_NONE_FIELDS)
    if carries:
        values = _FEAT.unpack_from(view, _HEAD.size)
        for v in values:
            if not math.isfinite(v):
                return (BAD_VALUE, *_NONE_FIELDS)
        out[:] = values
    return OK, fields[6], fields[7], fields[3], fields[5], kind, fields[9], fields[10]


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
    data: int = 0          # of them: deadband updates (DATA)
    resends: int = 0       # re-sent rows (RESEND)
    keepalives: int = 0    # header-only keep-alives
    acks: int = 0          # header-only acknowledgements
    on_time: int = 0       # handed to the receiver at the tick the channel's schedule said
    late: int = 0          # handed on later than that (the sender or this endpoint was woken late)
    duplicate: int = 0     # a second copy of a slot already received
    stale: int = 0         # a slot outside the session's rows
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

    @property
    def used(self) -> int:
        """Packets handed to the transport's receiver."""
        return self.on_time + self.late

    def count(self, status: int) -> None:
        """Count one datagram that :func:`decode_into` refused."""
        name = STATUS_NAMES[status]
        if name in self.rejected:
            self.rejected[name] += 1
        else:
            self.malformed[name] += 1

    def count_kind(self, kind: int) -> None:
        """Count one accepted datagram by its transport kind."""
        if kind == DATA:
            self.data += 1
        elif kind == RESEND:
            self.resends += 1
        elif kind == KEEPALIVE:
            self.keepalives += 1
        else:
            self.acks += 1

    def to_json(self) -> dict:
        return {"received": self.received, "data": self.data, "resends": self.resends, "keepalives": self.keepalives,
                "acks": self.acks, "used": self.used, "on_time": self.on_time, "late": self.late,
                "duplicate": self.duplicate, "stale": self.stale, "reordered": self.reordered,
                "malformed": dict(self.malformed), "malformed_total": self.malformed_total,
                "rejected": dict(self.rejected), "rejected_total": self.rejected_total, "bye": self.bye}
