"""Live sessions over loopback UDP (short ones): the closed loop across two processes computes the
simulator's rows, the receiver conceals only when the transport says so, counts are consistent,
malformed packets are counted and dropped, a dead peer is an outage, SIGTERM stops everything.

The machine is shared, so nothing here asserts on deadline misses or timings; where a process is
woken late, its packets come in after their scheduled tick, and the session may depart from its
in-process twin from that tick on (the invariants below say "before the first late packet's tick").
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import time
import zlib

import numpy as np
import torch

from lefo.conceal.fitting import fit_on_loop
from lefo.conceal.loop import closed_loop_run, reference_run
from lefo.conceal.session import TRAINING_SEED_OFFSET
from lefo.io import write_trace
from lefo.model.nets import build_network
from lefo.model.normalise import Normaliser
from lefo.model.predictor import LefoPredictor
from lefo.network.transport import CURRENT, TransportConfig
from lefo.realtime import packet as pk
from lefo.realtime.lean import LeanModel
from lefo.realtime.teleop import TeleopConfig, TeleopSession, format_report, problems
from lefo.sim import get_scenario
from lefo.sim.runner import run
from lefo.trace import Trace
from lefo.windows import WindowSpec

from conftest import sine_lag_trace, smooth_trace

torch.set_num_threads(1)
DATASET = "tapping_max_stiffness_z"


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
    """Damaged datagrams; the last three authentic (the session's key), so they reach the side, kind and value checks."""
    good = pk.encode("human", 5, 5000, np.zeros(9))
    bad = bytearray(good)
    bad[4] = 9  # unknown version (checked before the checksum)
    flipped = bytearray(good)
    flipped[50] ^= 0x10
    kind = bytearray(pk.encode("human", 5, 5000, None, session=session, counter=10**6 + 2, kind=pk.KEEPALIVE))
    kind[28] = pk.DATA  # a data kind in a header-only datagram, checksum and tag made good again
    struct.pack_into("<I", kind, 40, zlib.crc32(bytes(kind[:40])))
    kind[44:60] = hmac.new(key, bytes(kind[:44]), hashlib.sha256).digest()[:16]
    return {"truncated": good[:30], "bad_magic": b"XXXX" + good[4:], "bad_version": bytes(bad),
            "bad_crc": bytes(flipped),
            "bad_side": pk.encode("robot", 5, 5000, np.zeros(9), session=session, counter=10**6, key=key),
            "bad_value": pk.encode("human", 5, 5000, np.full(9, np.inf), session=session, counter=10**6 + 1, key=key),
            "bad_kind": bytes(kind)}


def run_session(tmp_path, trace, config, models=None, inject=None):
    session = TeleopSession(trace, config, models or {}, tmp_path)
    try:
        session.start()
        if inject is not None:
            time.sleep(0.7)  # the loops are running (t0 is 0.2 s after start)
            inject(session)
        report = session.wait(timeout_s=120)
    finally:
        session.terminate()
        session.close()
    report["problems"] = problems(report)
    (tmp_path / "report.json").write_text(json.dumps(report, indent=1))  # kept for a failing run
    return session, report


def live(tmp_path, side):
    return {k: np.load(tmp_path / f"{side}_{k}.npy") for k in ("used", "state", "held", "rows", "kind")}


def first_late(report) -> int:
    dues = [e["first_late_due"] for e in report["endpoints"].values() if e["first_late_due"] >= 0]
    return min(dues) if dues else 10**9


def check_receivers(tmp_path, report, peer_rows, init):
    """The receiver conceals exactly where the transport says the value is stale or superseded;
    where it is current, it uses the peer's row of the update it holds (what that packet carried)."""
    for side, role in (("human", "operator"), ("robot", "remote")):
        a = live(tmp_path, side)
        current = a["state"] == CURRENT
        held = a["held"][current]
        expected = np.where((held >= 0)[:, None], peer_rows[side][np.maximum(held, 0)], init[side])
        np.testing.assert_array_equal(a["used"][current], expected)
        e = report["endpoints"][role]
        assert e["rows_concealed"] == int((~current).sum()) == e["concealment"]["concealed_rows"]
        d, late = e["departure_from_in_process"], first_late(report)
        for name in ("used", "rows", "state"):  # identical to the twin up to the first late packet's tick
            assert d[name]["first_tick"] == -1 or d[name]["first_tick"] >= late, (name, d, late)
        p = e["packets"]
        assert (p["received"] - p["bye"] == p["on_time"] + p["late"] + p["duplicate"] + p["stale"]
                + p["dropped_by_impairment"] + e["in_flight_at_end"]), p
        assert p["data"] + p["resends"] + p["keepalives"] + p["acks"] + p["bye"] == p["received"], p


def test_closed_loop_session_is_the_simulator_across_two_processes(tmp_path):
    """No loss: the twin is the simulator's loss-free run bit for bit; the live rows are the twin's
    up to the first late packet; the fitted kernel is what the endpoints ran."""
    config = TeleopConfig(duration_s=1.5, mode="closed-loop", dataset=DATASET, sim_seed=2, method="ridge-direct",
                          delay_ms=4.0, period_us=2000)  # 4 ticks of delay: room for a process woken late
    session, report = run_session(tmp_path, None, config)
    assert not report["problems"], report["problems"]
    ref = reference_run(DATASET, seed=2, duration=1.5, link=config.link())
    for side in ("human", "robot"):
        np.testing.assert_array_equal(session.twin["method"][side]["rows"], ref.trace.side(side))
    rows = {s: live(tmp_path, s)["rows"] for s in ("human", "robot")}
    check_receivers(tmp_path, report, {"human": rows["robot"], "robot": rows["human"]},
                    {"human": np.r_[rows["human"][0, :3], np.zeros(6)], "robot": rows["human"][0]})
    late = first_late(report)
    for side in ("human", "robot"):  # the live loop is the simulator's until a packet came in late
        stop = min(late, 1500)
        np.testing.assert_array_equal(rows[side][:stop], ref.trace.side(side)[:stop])
    for e in report["endpoints"].values():
        assert e["mode"] == "closed-loop" and e["method"] == e["kernel"] == "ridge-direct"
        assert e["sent"]["keepalives"] > 0 and e["packets"]["dropped_by_impairment"] == 0
    assert report["boundary"] is None and "closed-loop" in format_report(report)


def test_closed_loop_session_with_loss_conceals_only_when_the_transport_says(tmp_path):
    config = TeleopConfig(duration_s=1.5, mode="closed-loop", dataset=DATASET, sim_seed=3, method="ridge-direct",
                          loss_rate=0.1, burst_mean=5.0, delay_ms=4.0, period_us=2000)
    session, report = run_session(tmp_path, None, config)
    assert not report["problems"], report["problems"]
    # the twin is the simulator's lossy run with the same fitted kernels and channel seeds
    fit = closed_loop_run(DATASET, None, seed=3 + TRAINING_SEED_OFFSET, duration=1.5, loss="none",
                          link=config.link())
    kernels = {s: fit_on_loop("ridge-direct", s, fit) for s in ("human", "robot")}
    sim = run(get_scenario(DATASET), 3, 1.5, link=config.link(), transport=TransportConfig.parse(config.transport),
              kernels=kernels)
    np.testing.assert_array_equal(session.twin["method"]["human"]["rows"], sim.trace.human)
    np.testing.assert_array_equal(session.twin["method"]["robot"]["used"], sim.used_robot)
    rows = {s: live(tmp_path, s)["rows"] for s in ("human", "robot")}
    check_receivers(tmp_path, report, {"human": rows["robot"], "robot": rows["human"]},
                    {"human": np.r_[rows["human"][0, :3], np.zeros(6)], "robot": rows["human"][0]})
    for e in report["endpoints"].values():
        assert e["packets"]["dropped_by_impairment"] > 0 and e["rows_concealed"] > 0, e
        ip = e["in_process"]
        assert ip["hold"]["concealed_rows"] > 0 and set(ip["ratio_to_hold_concealed"]) == {"position", "velocity",
                                                                                           "force"}


def test_replay_session_counts_malformed_packets_and_the_boundary(tmp_path):
    tr = smooth_trace(4000)
    config = TeleopConfig(duration_s=1.5, start_row=2400, loss_rate=0.1, burst_mean=5.0, jitter_ms=1.0,
                          duplicate=0.05, seed=4)

    def inject(session):
        key = pk.read_key(session.key_path)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for data in malformed_datagrams(session.session_id, key).values():
                s.sendto(data, ("127.0.0.1", session.ports["robot"]))

    session, report = run_session(tmp_path, tr, config, lean_pair(tr), inject)
    op, rem = report["endpoints"]["operator"], report["endpoints"]["remote"]
    assert op["exit_code"] == 0 and rem["exit_code"] == 0, report
    assert op["rows"] == rem["rows"] == 1500
    for name in malformed_datagrams(0, bytes(32)):
        assert rem["packets"]["malformed"][name] == 1, (name, rem["packets"])
    assert rem["authenticated"] and op["authenticated"]
    assert op["packets"]["rejected_total"] == rem["packets"]["rejected_total"] == 0
    for side in ("human", "robot"):  # the seeded jitter reorders slots; the held update index never goes back
        held = live(tmp_path, side)["held"]
        assert (np.diff(held) >= 0).all() and (np.diff(held) > 1).any()
    part = tr.slice(2400, 3900)
    check_receivers(tmp_path, report, {"human": part.robot, "robot": part.human},
                    {"human": part.robot[0], "robot": part.human[0]})
    for e in (op, rem):
        assert e["mode"] == "replay" and e["method"] == "lefo"
        assert e["sent"]["data"] == 1500 and e["sent"]["keepalives"] == 0  # a replay sends every row
        assert 0 < e["packets"]["dropped_by_impairment"] < 400  # 10 % loss, seeded
        assert e["rows_concealed"] > 0
    o = op["sent"]
    assert rem["packets"]["received"] == o["total"] + o["duplicated"] - o["send_errors"] + rem["packets"]["bye"]
    assert report["boundary"]["robot"]["hidden_own_features"][0] == "position_x"
    text = format_report(report)
    assert "malformed 7" in text and "receive path" in text and "replay" in text and "hides its own force" in text
    json.dumps(report, allow_nan=False)


def test_dead_operator_is_an_outage_and_the_remote_finishes(tmp_path):
    tr = smooth_trace(3000)
    config = TeleopConfig(duration_s=2.0, method="hold", start_row=500)

    def kill(session):
        session.procs["human"].kill()

    session, report = run_session(tmp_path, tr, config, inject=kill)
    op, rem = report["endpoints"]["operator"], report["endpoints"]["remote"]
    assert "error" in op and op["exit_code"] == -signal.SIGKILL, op
    assert rem["exit_code"] == 0 and rem["ticks"] >= 2000 and rem["rows"] == 2000, rem
    assert rem["outage"] and rem["stopped_by_signal"] is None, rem
    assert rem["concealment"]["longest_concealed_run"] > 1000 and rem["packets"]["bye"] == 0, rem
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


def test_the_replay_receiver_reads_no_own_sample_that_depends_on_the_lost_stream():
    """Perturb, inside the first concealment run of each receiver, every own feature the boundary
    hides: nothing it used up to the end of that run moves. Perturbing a feature it may see does."""
    from lefo.conceal.replay import Boundary
    from lefo.network.channel import Channel
    from lefo.realtime.session_setup import held_view, in_process, replay_sides, session_kernels

    tr = sine_lag_trace(3000)
    cfg = TeleopConfig(loss_rate=0.2, burst_mean=8.0, seed=5)
    link, transport = cfg.link(), TransportConfig.parse(cfg.transport)
    kernels = session_kernels("var", "replay", models={}, guard=0.5, transport=transport, link=link,
                              fit_trace=tr.slice(0, 2000))
    assert held_view(tr.slice(0, 2000), transport, link).receivers["human"].used.shape == (2000, 9)
    part = tr.slice(2000, 3000)
    arrival = {d: Channel(getattr(link, d)).schedule(len(part)) for d in ("forward", "backward")}

    def used(trace):
        sides = in_process(replay_sides(trace, kernels, transport, link, Boundary()), arrival)
        return {s: (sides[s].used.copy(), sides[s].state.copy()) for s in ("human", "robot")}

    base = used(part)
    for side, hidden, visible in (("human", slice(6, 9), slice(0, 3)), ("robot", slice(0, 9), None)):
        u, state = base[side]
        concealed = np.flatnonzero(state != 0)
        a = concealed[0]
        b = a + int(np.argmax(state[a:] == 0)) - 1  # the run's last tick
        for cols, should_move in ((hidden, False), (visible, True)):
            if cols is None:
                continue
            human, robot = part.human.copy(), part.robot.copy()
            own = human if side == "human" else robot
            own[a:b + 1, cols] += np.random.default_rng(0).normal(0.0, 0.01, own[a:b + 1, cols].shape)
            moved = used(Trace(part.time, human, robot, name="perturbed"))[side][0]
            if should_move:
                assert not np.array_equal(moved[:b + 1], u[:b + 1]), side
            else:
                np.testing.assert_array_equal(moved[:b + 1], u[:b + 1])


def test_the_cli_runs_every_method_kind_and_says_what_is_wrong(tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    base = [sys.executable, "-m", "lefo", "teleop", "--dataset", DATASET, "--sim-duration", "6"]
    out = subprocess.run(base + ["--method", "var", "--duration", "0.5", "--loss", "0.1", "--json"],
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    report = json.loads(out.stdout)
    assert report["mode"] == "replay" and report["boundary"]["human"]["hidden_own_features"] == [
        "force_x", "force_y", "force_z"]
    assert {e["method"] for e in report["endpoints"].values()} == {"var"}
    for args, message in ((["--closed-loop", "--trace", "x.csv"], "a recorded --trace can only be replayed"),
                          (["--method", "nosuch"], "unknown method 'nosuch'"),
                          (["--method", "lefo"], "give --checkpoint"),
                          (["--transport", "fast"], "TransportConfig.scheme must be one of")):
        cmd = [sys.executable, "-m", "lefo", "teleop", *(args if "--trace" in args else base[4:] + ["--duration", "0.5"] + args)]
        bad = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
        assert bad.returncode != 0 and message in bad.stderr and "Traceback" not in bad.stderr, (args, bad.stderr)
