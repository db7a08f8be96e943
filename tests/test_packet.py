"""The binary packet: round trip, every malformed case is a status code (never a crash), the
HMAC tag and session id refuse forgeries, and the replay window refuses repeats."""

from __future__ import annotations

import hashlib
import hmac
import struct
import zlib

import numpy as np
import pytest

from lefo.errors import ConfigError
from lefo.realtime import packet as pk


KEY = bytes(range(32))


def sample() -> np.ndarray:
    return np.array([0.01, -0.02, 0.03, 0.1, -0.2, 0.3, 1.5, -2.5, 8.0])


def test_round_trip_and_layout():
    data = pk.encode("human", 123456, 987654321, sample(), pk.FLAG_DUPLICATE, session=77, counter=9, key=KEY,
                     kind=pk.RESEND, update=123456, ack=4321)
    assert len(data) == pk.PACKET_SIZE == 132
    assert data[:4] == pk.MAGIC and data[4] == pk.PACKET_VERSION == 3
    out = np.zeros(9)
    got = pk.decode_into(data, len(data), "human", out, session=77, key=KEY)
    assert got == (pk.OK, 123456, 987654321, pk.FLAG_DUPLICATE, 9, pk.RESEND, 123456, 4321)
    np.testing.assert_array_equal(out, sample())  # float64: the rows travel unrounded
    # an independent reading of the layout and of the tag (HMAC-SHA-256, first 16 bytes)
    fields = struct.unpack("<4sBBHIIIQBxxxii9dI16s", data)
    assert fields[2] == 0 and fields[4] == 77 and fields[5] == 9 and fields[6] == 123456 and fields[8] == pk.RESEND
    assert fields[9] == 123456 and fields[10] == 4321
    assert fields[-2] == zlib.crc32(data[:112])
    assert fields[-1] == hmac.new(KEY, data[:116], hashlib.sha256).digest()[:16]


def test_header_only_packets_carry_no_row():
    for kind in (pk.KEEPALIVE, pk.ACK):
        data = pk.encode("robot", 50, 7, None, session=3, counter=4, key=KEY, kind=kind, update=41, ack=-1)
        assert len(data) == pk.HEADER_PACKET_SIZE == 60
        out = np.full(9, 42.0)
        assert pk.decode_into(data, len(data), "robot", out, session=3, key=KEY) == (pk.OK, 50, 7, 0, 4, kind, 41, -1)
        assert np.all(out == 42.0)
        fields = struct.unpack("<4sBBHIIIQBxxxiiI16s", data)
        assert fields[-2] == zlib.crc32(data[:40])
    # a data kind in a header-only length, or a header kind with a row: refused
    short = bytearray(pk.encode("robot", 1, 1, None, kind=pk.KEEPALIVE))
    short[28] = pk.DATA
    struct.pack_into("<I", short, 40, zlib.crc32(bytes(short[:40])))
    assert pk.decode_into(bytes(short), 60, "robot", np.zeros(9))[0] == pk.BAD_KIND
    with pytest.raises(ConfigError, match="packet kind"):
        pk.encode("robot", 1, 1, None, kind=0)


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
    struct.pack_into("<I", b, 112, zlib.crc32(bytes(b[:112])))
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
        "crc": corrupt(good, 114, good[114] ^ 0xFF),
        "payload_bit": corrupt(good, 50, good[50] ^ 0x01),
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
        n = int(rng.integers(0, 150))
        data = bytes(rng.integers(0, 256, size=n, dtype=np.uint8))
        if i % 3 == 0:  # mostly-valid packets with random damage
            b = bytearray(good)
            b[int(rng.integers(0, 116))] ^= int(rng.integers(1, 256))
            data = bytes(b)
        status, *_ = pk.decode_into(data, len(data), "human", out)
        assert status in range(len(pk.STATUS_NAMES))
        seen.add(status)
    assert pk.OK not in seen and {pk.TRUNCATED, pk.BAD_MAGIC, pk.BAD_CRC} <= seen


def test_stats_json_names_every_malformed_kind():
    stats = pk.PacketStats()
    stats.malformed["bad_crc"] += 2
    js = stats.to_json()
    stats.count(pk.BAD_MAC)
    stats.count(pk.BAD_SIDE)
    js = stats.to_json()
    assert js["malformed_total"] == 3 and set(js["malformed"]) == set(pk.MALFORMED)
    assert js["rejected"]["unauthenticated"] == 1 and js["rejected_total"] == 1
    assert set(js["malformed"]) | set(js["rejected"]) == set(pk.STATUS_NAMES[1:]) | {"replayed", "wrong_source"}


def test_tag_refuses_forgeries_and_other_sessions():
    out = np.full(9, 42.0)
    good = pk.encode("robot", 7, 7000, sample(), session=5, counter=1, key=KEY)
    assert pk.decode_into(good, len(good), "robot", out, session=5, key=KEY)[0] == pk.OK
    out[:] = 42.0
    forged = {  # each one CRC-valid: the checksum alone would take it
        "no key": pk.encode("robot", 8, 8000, sample(), session=5, counter=2),
        "another key": pk.encode("robot", 8, 8000, sample(), session=5, counter=2, key=bytes(32)),
        "edited sample": recrc(corrupt(good, 50, good[50] ^ 0x01)),
        "edited flags (a BYE)": recrc(corrupt(good, 6, pk.FLAG_BYE)),
    }
    for name, data in forged.items():
        assert zlib.crc32(data[:112]) == struct.unpack_from("<I", data, 112)[0], name
        assert pk.decode_into(data, len(data), "robot", out, session=5, key=KEY)[0] == pk.BAD_MAC, name
    other = pk.encode("robot", 8, 8000, sample(), session=6, counter=2, key=KEY)
    assert pk.decode_into(other, len(other), "robot", out, session=5, key=KEY)[0] == pk.WRONG_SESSION
    assert np.all(out == 42.0)
    # without a key (an unauthenticated loopback session) the tag is not looked at
    assert pk.decode_into(forged["no key"], pk.PACKET_SIZE, "robot", out, session=5)[0] == pk.OK
    # ... but the session id still is: a stale datagram of an earlier session on a reused port
    assert pk.decode_into(forged["no key"], pk.PACKET_SIZE, "robot", out, session=4)[0] == pk.WRONG_SESSION


def test_replay_window_takes_each_counter_once():
    w = pk.ReplayWindow(64)
    assert [w.accept(c) for c in (0, 1, 5, 3, 3, 5, 2)] == [True, True, True, True, False, False, True]
    assert w.accept(200) and not w.accept(200)
    assert not w.accept(136)  # 64 below the highest: outside the window, refused
    assert w.accept(137) and w.accept(199) and not w.accept(137)
    # an independent model: a set of seen counters and the window's lower edge
    rng = np.random.default_rng(1)
    w, seen, high = pk.ReplayWindow(64), set(), -1
    for c in rng.integers(0, 400, size=3000):
        c = int(c)
        expected = c > high - 64 and c not in seen
        assert w.accept(c) == expected
        if expected:
            seen.add(c)
            high = max(high, c)


def test_keys_from_file_and_environment(tmp_path, monkeypatch):
    key = pk.new_key()
    path = pk.write_key(tmp_path / "k", key)
    assert (path.stat().st_mode & 0o777) == 0o600 and pk.read_key(path) == key
    monkeypatch.setenv(pk.KEY_ENV, key.hex())
    assert pk.read_key(None) == key
    monkeypatch.setenv(pk.KEY_ENV, "zz")
    with pytest.raises(ConfigError, match="hex digits"):
        pk.read_key(None)
    (tmp_path / "short").write_text("abcd")
    with pytest.raises(ConfigError, match="at least 16 bytes"):
        pk.read_key(tmp_path / "short")
    with pytest.raises(ConfigError, match="cannot read"):
        pk.read_key(tmp_path / "missing")
    monkeypatch.delenv(pk.KEY_ENV)
    assert pk.read_key(None) is None
    assert 1 <= pk.new_session_id() <= 0xFFFFFFFF
