"""The live session under attack, over real UDP sockets on 127.0.0.1: forged (CRC-valid)
samples and BYEs, other sessions' datagrams, replays and other sources are counted and never
used; a non-loopback bind needs a key; an incomplete session is a failing exit code."""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lefo.errors import ConfigError
from lefo.io import write_trace
from lefo.realtime import packet as pk
from lefo.realtime.endpoint import EndpointConfig, is_loopback
from lefo.realtime.link import Link
from lefo.realtime.teleop import TeleopConfig, TeleopSession

from conftest import smooth_trace

KEY = bytes(range(1, 33))


def endpoint_config(tmp_path, **kw) -> EndpointConfig:
    return EndpointConfig(role="remote", side="robot", mode="replay", inputs=str(tmp_path / "in.npz"),
                          out=str(tmp_path), method="hold", kernel=str(tmp_path / "k.safetensors"), **kw)


def test_forged_replayed_and_foreign_datagrams_are_never_used(tmp_path):
    tr = smooth_trace(3000)
    session = TeleopSession(tr, TeleopConfig(duration_s=1.2, method="hold", start_row=1000), {}, tmp_path)
    try:
        session.start()
        time.sleep(0.6)  # both loops run and the remote has pinned the operator's address
        key, sid, port = pk.read_key(session.key_path), session.session_id, session.ports["robot"]
        far = np.full(9, 50.0)  # far from the trace: used once, it would wreck the "arrived" score
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for row in range(700, 720):  # CRC-valid forged samples for rows still to come
                s.sendto(pk.encode("human", row, 0, far, session=sid, counter=row), ("127.0.0.1", port))
            s.sendto(pk.encode("human", 0, 0, far, pk.FLAG_BYE, session=sid, counter=5), ("127.0.0.1", port))
            s.sendto(pk.encode("human", 730, 0, far, session=sid + 1, counter=9, key=key), ("127.0.0.1", port))
            # an authentic datagram (the right key and session) from another address
            s.sendto(pk.encode("human", 740, 0, far, session=sid, counter=10**6, key=key), ("127.0.0.1", port))
        report = session.wait(timeout_s=60)
    finally:
        session.terminate()
        session.close()
    rem = report["endpoints"]["remote"]
    p = rem["packets"]
    assert rem["exit_code"] == 0 and rem["rows"] == 1200, rem
    assert p["rejected"] == {"unauthenticated": 21, "wrong_session": 1, "replayed": 0, "wrong_source": 1}, p
    assert p["malformed_total"] == 0 and p["bye"] <= 1, p  # the operator's own BYE only, if it came in time
    assert rem["peer_bye_tick"] == -1 or rem["peer_bye_tick"] > 1100, rem  # ... at the end, not the forged one
    used, state, held = (np.load(tmp_path / f"robot_{k}.npy") for k in ("used", "state", "held"))
    current = (state == 0) & (held >= 0)
    np.testing.assert_array_equal(used[current], tr.human[1000:2200][held[current]])  # nothing forged was used
    assert np.abs(used).max() < 5.0 < np.abs(far).min()


def _receive_all(link: Link, timeout_s: float = 1.0) -> list[tuple[int, int]]:
    got, end = [], time.monotonic() + timeout_s
    while time.monotonic() < end:
        select.select([link.sock], [], [], 0.05)
        while link.receive() == pk.OK:
            got.append(link.last)
        if got and not select.select([link.sock], [], [], 0.05)[0]:
            break
    return got


def test_a_replayed_datagram_from_the_pinned_peer_is_refused(tmp_path):
    cfg = endpoint_config(tmp_path, session_id=3)
    link = Link(cfg, KEY)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
            peer.bind(("127.0.0.1", 0))
            addr = link.sock.getsockname()
            first = pk.encode("human", 1, 0, np.zeros(9), session=3, counter=0, key=KEY)
            copy = pk.encode("human", 1, 0, np.zeros(9), pk.FLAG_DUPLICATE, session=3, counter=1, key=KEY)
            for data in (first, first, copy, first):  # the same bytes again = a captured datagram replayed
                peer.sendto(data, addr)
            assert [g[:2] for g in _receive_all(link)] == [(1, 0), (1, pk.FLAG_DUPLICATE)]
            assert link.stats.rejected["replayed"] == 2
            for c in range(2, 5000):  # a long run moves the window on: counter 1 is far behind it
                peer.sendto(pk.encode("human", c, 0, np.zeros(9), session=3, counter=c, key=KEY), addr)
                if c % 500 == 0:
                    _receive_all(link, 0.2)
            _receive_all(link, 0.2)
            peer.sendto(copy, addr)
            assert _receive_all(link, 0.3) == []
            assert link.stats.rejected["replayed"] == 3 and link.stats.rejected["wrong_source"] == 0
    finally:
        link.sock.close()


def test_non_loopback_bind_needs_a_key(tmp_path, monkeypatch):
    monkeypatch.delenv(pk.KEY_ENV, raising=False)
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and not is_loopback("0.0.0.0")
    cfg = endpoint_config(tmp_path, bind="0.0.0.0")
    with pytest.raises(ConfigError, match="refusing to bind '0.0.0.0' without a session key"):
        cfg.session_key()
    assert endpoint_config(tmp_path).session_key() is None  # loopback
    monkeypatch.setenv(pk.KEY_ENV, KEY.hex())
    assert cfg.session_key() == KEY
    with pytest.raises(ConfigError, match="without authentication"):
        TeleopConfig(bind="0.0.0.0", authenticate=False)
    with pytest.raises(ConfigError, match="unknown field"):
        EndpointConfig.from_json({**cfg.to_json(), "secret": 1})
    assert EndpointConfig.from_json(json.loads(json.dumps(cfg.to_json()))) == cfg


def test_endpoint_process_refuses_an_open_bind_without_a_key(tmp_path):
    cfg = endpoint_config(tmp_path, bind="0.0.0.0")
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(cfg.to_json()))
    env = {k: v for k, v in os.environ.items() if k != pk.KEY_ENV}
    proc = subprocess.run([sys.executable, "-m", "lefo.realtime.endpoint", str(path)], capture_output=True,
                          text=True, timeout=120, env=env)
    assert proc.returncode == 2, proc
    assert "refusing to bind '0.0.0.0' without a session key" in proc.stdout and "Traceback" not in proc.stderr


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def test_teleop_exits_nonzero_when_an_endpoint_dies(tmp_path):
    path = tmp_path / "trace.csv"
    write_trace(smooth_trace(6000), path)
    proc = subprocess.Popen([sys.executable, "-m", "lefo", "teleop", "--trace", str(path), "--method", "hold",
                             "--duration", "3", "--start-row", "0", "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        deadline, started = time.monotonic() + 90, False
        while time.monotonic() < deadline and not started:
            if select.select([proc.stderr], [], [], 1.0)[0]:
                line = proc.stderr.readline()
                started = "session started" in line
                if not line:
                    break
        assert started, "the session did not start"
        time.sleep(0.8)
        endpoints = _children(proc.pid)
        assert len(endpoints) == 2, endpoints
        os.kill(endpoints[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1, (out, err)
    report = json.loads(out)
    assert not report["complete"] and "did not complete" in err and "died" in err


def test_a_session_with_a_given_key_on_an_open_bind(tmp_path, monkeypatch):
    monkeypatch.delenv(pk.KEY_ENV, raising=False)
    key_file = pk.write_key(tmp_path / "shared.key", KEY)
    config = TeleopConfig(duration_s=0.5, method="hold", start_row=500, bind="0.0.0.0", key_file=str(key_file))
    session = TeleopSession(smooth_trace(2000), config, {}, tmp_path / "w")
    (tmp_path / "w").mkdir()
    try:
        session.start()
        report = session.wait(timeout_s=60)
    finally:
        session.terminate()
        session.close()
    assert session.key_path == key_file.resolve() and not (tmp_path / "w" / "session.key").exists()
    for e in report["endpoints"].values():
        assert e["exit_code"] == 0 and e["authenticated"] and e["rows"] == 500, e
        assert e["packets"]["rejected_total"] == 0 and e["packets"]["used"] > 400, e["packets"]
        assert e["departure_from_in_process"]["used"]["max_abs"] < np.inf
