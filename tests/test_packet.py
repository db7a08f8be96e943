"""The binary packet: round trip, and every malformed case is a status code, never a crash."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from lefo.realtime import packet as pk


def sample() -> np.ndarray:
    return np.array([0.01, -0.02, 0.03, 0.1, -0.2, 0.3, 1.5, -2.5, 8.0])


def test_round_trip_and_layout():
    data = pk.encode("human", 123456, 987654321, sample(), pk.FLAG_DUPLICATE)
    assert len(data) == pk.PACKET_SIZE == 60
    assert data[:4] == pk.MAGIC and data[4] == pk.PACKET_VERSION
    out = np.zeros(9)
    status, seq, time_us, flags = pk.decode_into(data, len(data), "human", out)
    assert (status, seq, time_us, flags) == (pk.OK, 123456, 987654321, pk.FLAG_DUPLICATE)
    np.testing.assert_array_equal(out, sample().astype(np.float32))
    # an independent reading of the layout
    fields = struct.unpack("<4sBBHIQ9fI", data)
    assert fields[2] == 0 and fields[4] == 123456 and fields[-1] == zlib.crc32(data[:56])


def test_sequence_wraps_at_32_bits():
    out = np.zeros(9)
    data = pk.encode("robot", 2**32 + 5, 1, sample())
    assert pk.decode_into(data, len(data), "robot", out)[1] == 5


def corrupt(data: bytes, offset: int, value: int) -> bytes:
    b = bytearray(data)
    b[offset] = value
    return bytes(b)


def recrc(data: bytes) -> bytes:
    b = bytearray(data)
    struct.pack_into("<I", b, 56, zlib.crc32(bytes(b[:56])))
    return bytes(b)


@pytest.mark.parametrize("case,expected", [
    ("truncated", pk.TRUNCATED), ("empty", pk.TRUNCATED), ("oversize", pk.TRUNCATED),
    ("magic", pk.BAD_MAGIC), ("version", pk.BAD_VERSION), ("crc", pk.BAD_CRC),
    ("payload_bit", pk.BAD_CRC), ("side", pk.BAD_SIDE), ("nan", pk.BAD_VALUE),
])
def test_malformed_packets_give_their_status(case, expected):
    good = pk.encode("robot", 7, 7000, sample())
    bad = {
        "truncated": good[:-1], "empty": b"", "oversize": good + b"\x00",
        "magic": corrupt(good, 0, ord("X")),
        "version": recrc(corrupt(good, 4, 99)),  # a future version with a valid checksum
        "crc": corrupt(good, 58, good[58] ^ 0xFF),
        "payload_bit": corrupt(good, 30, good[30] ^ 0x01),
        "side": pk.encode("human", 7, 7000, sample()),
        "nan": pk.encode("robot", 7, 7000, np.array([np.nan] + [0.0] * 8)),
    }[case]
    out = np.full(9, 42.0)
    status, *_ = pk.decode_into(bad, len(bad), "robot", out)
    assert status == expected
    if status != pk.BAD_VALUE:
        assert np.all(out == 42.0)  # nothing is written for a rejected packet


def test_random_bytes_never_crash():
    rng = np.random.default_rng(0)
    out = np.zeros(9)
    good = pk.encode("human", 1, 2, sample())
    seen = set()
    for i in range(3000):
        n = int(rng.integers(0, 80))
        data = bytes(rng.integers(0, 256, size=n, dtype=np.uint8))
        if i % 3 == 0:  # mostly-valid packets with random damage
            b = bytearray(good)
            b[int(rng.integers(0, 60))] ^= int(rng.integers(1, 256))
            data = bytes(b)
        status, *_ = pk.decode_into(data, len(data), "human", out)
        assert status in range(len(pk.STATUS_NAMES))
        seen.add(status)
    assert pk.OK not in seen and {pk.TRUNCATED, pk.BAD_MAGIC, pk.BAD_CRC} <= seen


def test_stats_json_names_every_malformed_kind():
    stats = pk.PacketStats()
    stats.malformed["bad_crc"] += 2
    js = stats.to_json()
    assert js["malformed_total"] == 2 and set(js["malformed"]) == set(pk.STATUS_NAMES[1:])
