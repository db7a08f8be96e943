"""Live sessions over loopback UDP (short ones): counts are consistent, malformed packets are
counted and dropped, a dead peer is an outage, SIGTERM stops everything cleanly.

The machine is shared, so nothing here asserts on deadline misses or timings.
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from lefo.io import write_trace
from lefo.model.nets import build_network
from lefo.model.normalise import Normaliser
from lefo.model.predictor import LefoPredictor
from lefo.realtime import packet as pk
from lefo.realtime.lean import LeanModel
from lefo.realtime.teleop import TeleopConfig, TeleopSession, format_report, problems
from lefo.trace import Trace
from lefo.windows import WindowSpec

from _traces import smooth_trace

torch.set_num_threads(1)


def lean_pair(trace: Trace) -> dict[str, LeanModel]:
    out = {}
    for side, depth in (("human", 12), ("robot", 8)):
        torch.manual_seed(0)
        spec = WindowSpec(side)
        train = trace.split()[0]
        norm = Normaliser.fit(spec.build(train.human, train.robot), spec)
        net = build_network(spec.input_dim, 9 if side == "human" else 18, depth).eval()
        with torch.no_grad():  # a small output layer: predictions near hold, like a trained net
            list(net)[-1].weight.mul_(0.01)
        out[side] = LeanModel.from_predictor(LefoPredictor(spec, net, norm))
    return out


def malformed_datagrams(session: int, key: bytes) -> dict[str, bytes]:
    """Damaged datagrams; the last two authentic (the session's key), so they reach the side and value checks."""
    good = pk.encode("human", 5, 5000, np.zeros(9))
    bad = bytearray(good)
    bad[4] = 9  # unknown version (checked before the checksum)
    flipped = bytearray(good)
    flipped[33] ^= 0x10
    return {"truncated": good[:30], "bad_magic": b"XXXX" + good[4:], "bad_version": bytes(bad),
            "bad_crc": bytes(flipped),
            "bad_side": pk.encode("robot", 5, 5000, np.zeros(9), session=session, counter=10**6, key=key),
            "bad_value": pk.encode("human", 5, 5000, np.full(9, np.inf), session=session, counter=10**6 + 1, key=key)}


def test_short_session_counts_and_malformed_packets(tmp_path):
    tr = smooth_trace(4000)
    config = TeleopConfig(duration_s=1.5, start_row=1000, loss_rate=0.1, burst_mean=5.0, jitter_ms=1.0,
                          duplicate=0.05, seed=4)
    session = TeleopSession(tr, config, lean_pair(tr), tmp_path)
    try:
        session.start()
        time.sleep(0.7)  # the loop is running (t0 is 0.2 s after start)
        key = pk.read_key(session.key_path)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for data in malformed_datagrams(session.session_id, key).values():
                s.sendto(data, ("127.0.0.1", session.ports["robot"]))
        report = session.wait(timeout_s=60)
    finally:
        session.terminate()
        session.close()
    (tmp_path / "report.json").write_text(json.dumps(report, indent=1))  # kept for a failing run
    op, rem = report["endpoints"]["operator"], report["endpoints"]["remote"]
    assert op["exit_code"] == 0 and rem["exit_code"] == 0, report
    assert op["rows"] == rem["rows"] == 1500
    for name in malformed_datagrams(0, bytes(32)):
        assert rem["packets"]["malformed"][name] == 1, (name, rem["packets"])
    assert rem["authenticated"] and op["authenticated"]
    assert op["packets"]["rejected_total"] == rem["packets"]["rejected_total"] == 0
    # the seeded jitter sends some packets after later ones: counted, and used while still in the window
    assert op["packets"]["reordered"] > 0 and rem["packets"]["reordered"] > 0, (op["packets"], rem["packets"])
    assert op["packets"]["late"] > 0, op["packets"]
    for e, peer in ((op, rem), (rem, op)):
        p = e["packets"]
        assert p["sent"] + p["dropped_by_impairment"] == p["scheduled"] == 1500
        assert 0 < p["dropped_by_impairment"] < 400  # 10 % loss, seeded
        # every well-formed packet lands in exactly one bucket
        assert p["used"] + p["duplicate"] + p["stale"] + p["bye"] == p["received"], p
        assert e["rows_lost"] <= e["rows_concealed"] and e["rows_received"] + e["rows_lost"] == e["rows"]
        assert e["concealment"]["arrived"]["accuracy"] == pytest.approx(1.0)
        assert 0.0 < e["concealment"]["concealed"]["accuracy"] <= 1.0
        assert e["compute_us"]["p50"] > 0 and e["rows_received"] > 0.7 * e["rows"], e
    # loopback delivers what was sent: the remote got the operator's packets and duplicates
    o = op["packets"]
    assert rem["packets"]["received"] == o["sent"] + o["duplicated"] - o["send_errors"] + rem["packets"]["bye"], (o, rem)
    text = format_report(report)
    assert "malformed 6" in text and "compute per tick" in text
    json.dumps(report, allow_nan=False)


def test_dead_operator_is_an_outage_and_the_remote_finishes(tmp_path):
    tr = smooth_trace(3000)
    config = TeleopConfig(duration_s=2.0, method="hold", start_row=500)
    session = TeleopSession(tr, config, {}, tmp_path)
    try:
        session.start()
        time.sleep(0.6)
        session.procs["human"].kill()
        report = session.wait(timeout_s=60)
    finally:
        session.terminate()
        session.close()
    op, rem = report["endpoints"]["operator"], report["endpoints"]["remote"]
    assert "error" in op and op["exit_code"] == -signal.SIGKILL, op
    assert rem["exit_code"] == 0 and rem["ticks"] >= 2000 and rem["rows"] == 2000, rem
    assert rem["outage"] and rem["stopped_by_signal"] is None, rem
    assert rem["longest_concealed_run"] > 1000 and rem["packets"]["bye"] == 0, rem
    assert "died" in format_report(report)
    assert problems(report) == ["the operator endpoint died before writing its report (exit code -9)"]


def test_sigterm_stops_the_teleop_command_cleanly(tmp_path):
    tr = smooth_trace(12000)
    path = tmp_path / "trace.csv"
    write_trace(tr, path)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "lefo", "teleop", "--trace", str(path), "--method", "hold",
                             "--duration", "8", "--loss", "0.05", "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 90
        started = False
        while time.monotonic() < deadline and not started:
            ready, _, _ = select.select([proc.stderr], [], [], 1.0)
            if ready:
                line = proc.stderr.readline()
                started = "session started" in line
                if not line:
                    break
        assert started, "the session did not start"
        time.sleep(1.5)  # the loops start 0.2 s after the session says it started
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, out
    report = json.loads(out)
    assert report["interrupted"] == "SIGTERM"
    for e in report["endpoints"].values():
        assert e["exit_code"] == 0 and e["stopped_by_signal"] == "SIGTERM", e
        assert 0 < e["ticks"] < 8000, e
