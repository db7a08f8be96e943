"""The haptic packet: a compact, versioned, checksummed binary datagram (60 bytes).

Layout (little-endian, ``struct`` format ``<4sBBHIQ9fI``)::

    offset size field
         0    4 magic      b"LeFo"
         4    1 version    PACKET_VERSION (1)
         5    1 side       0 = human (operator), 1 = robot (remote)
         6    2 flags      bit 0 FLAG_BYE (the sender is stopping), bit 1 FLAG_DUPLICATE
                           (a copy sent by the impairment stage: for statistics only)
         8    4 sequence   the sender's row number t (uint32)
        12    8 time_us    the sender's clock when sent, µs (uint64)
        20   36 features   position xyz (m), velocity xyz (m/s), force xyz (N), float32
        56    4 crc32      zlib.crc32 of bytes 0 … 55

:func:`decode_into` checks, in order, the length, magic, version, checksum and side and
returns a status code (never raises on bad bytes), writing the features into a
preallocated buffer — nothing is allocated per packet on the receive path except the
``struct`` tuple. Duplicated, reordered and stale packets are detected by the receiver
(:class:`~lefo.realtime.streaming.StreamingPredictor.receive` and :class:`PacketStats`).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

from ..features import N_FEATURES, SIDES

__all__ = [
    "PACKET_FORMAT", "PACKET_SIZE", "PACKET_VERSION", "MAGIC", "FLAG_BYE", "FLAG_DUPLICATE",
    "OK", "TRUNCATED", "BAD_MAGIC", "BAD_VERSION", "BAD_CRC", "BAD_SIDE", "BAD_VALUE",
    "STATUS_NAMES", "encode_into", "encode", "decode_into", "PacketStats",
]

MAGIC = b"LeFo"
PACKET_VERSION = 1
FLAG_BYE = 1
FLAG_DUPLICATE = 2
_BODY = struct.Struct("<4sBBHIQ9f")
_CRC = struct.Struct("<I")
PACKET_FORMAT = "<4sBBHIQ9fI"
PACKET_SIZE = _BODY.size + _CRC.size  # 60 bytes
_SIDE_CODE = {side: i for i, side in enumerate(SIDES)}

#: decode_into results.
OK, TRUNCATED, BAD_MAGIC, BAD_VERSION, BAD_CRC, BAD_SIDE, BAD_VALUE = range(7)
STATUS_NAMES = ("ok", "truncated", "bad_magic", "bad_version", "bad_crc", "bad_side", "bad_value")

assert struct.calcsize(PACKET_FORMAT) == PACKET_SIZE


def encode_into(buf: bytearray, side: str, seq: int, time_us: int, features: np.ndarray, flags: int = 0) -> None:
    """Write one packet into ``buf`` (a bytearray of PACKET_SIZE bytes)."""
    f = features
    _BODY.pack_into(buf, 0, MAGIC, PACKET_VERSION, _SIDE_CODE[side], flags, seq & 0xFFFFFFFF,
                    time_us & 0xFFFFFFFFFFFFFFFF, f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8])
    _CRC.pack_into(buf, _BODY.size, zlib.crc32(memoryview(buf)[:_BODY.size]))


def encode(side: str, seq: int, time_us: int, features: np.ndarray, flags: int = 0) -> bytes:
    """One packet as bytes (allocates; for tests and tools)."""
    buf = bytearray(PACKET_SIZE)
    encode_into(buf, side, seq, time_us, np.asarray(features, dtype=np.float64), flags)
    return bytes(buf)


def decode_into(data: bytes | bytearray | memoryview, nbytes: int, expect_side: str, out: np.ndarray) -> tuple[int, int, int, int]:
    """Check and unpack the first ``nbytes`` of ``data``.

    Returns ``(status, seq, time_us, flags)``; on ``OK`` the nine features are in ``out``
    (float64, (9,)). Non-finite features give BAD_VALUE (a corrupt or hostile sender).
    """
    if nbytes != PACKET_SIZE:
        return TRUNCATED, 0, 0, 0
    view = memoryview(data)[:nbytes]
    if view[:4] != MAGIC:
        return BAD_MAGIC, 0, 0, 0
    if view[4] != PACKET_VERSION:
        return BAD_VERSION, 0, 0, 0
    (crc,) = _CRC.unpack_from(view, _BODY.size)
    if zlib.crc32(view[:_BODY.size]) != crc:
        return BAD_CRC, 0, 0, 0
    fields = _BODY.unpack_from(view, 0)
    if fields[2] != _SIDE_CODE[expect_side]:
        return BAD_SIDE, 0, 0, 0
    out[:] = fields[6:6 + N_FEATURES]
    if not np.isfinite(out).all():
        return BAD_VALUE, 0, 0, 0
    return OK, fields[4], fields[5], fields[3]


@dataclass
class PacketStats:
    """Receive-side counters of one endpoint (ints only; updated without allocation)."""

    received: int = 0      # well-formed packets taken off the socket
    used: int = 0          # accepted into the predictor (on time, late or early)
    on_time: int = 0       # arrived before the row's deadline
    late: int = 0          # arrived after it but still used to resynchronise the window
    duplicate: int = 0     # a copy of a row already received
    stale: int = 0         # older than anything still useful (or too far ahead)
    reordered: int = 0     # came after a packet with a higher sequence number
    bye: int = 0           # the peer said it stops
    malformed: dict[str, int] = field(default_factory=lambda: {name: 0 for name in STATUS_NAMES[1:]})
    highest_seq: int = -1

    @property
    def malformed_total(self) -> int:
        return sum(self.malformed.values())

    def to_json(self) -> dict:
        return {"received": self.received, "used": self.used, "on_time": self.on_time, "late": self.late,
                "duplicate": self.duplicate, "stale": self.stale, "reordered": self.reordered,
                "malformed": dict(self.malformed), "malformed_total": self.malformed_total, "bye": self.bye}
