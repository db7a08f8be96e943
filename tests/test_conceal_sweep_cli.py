"""``lefo conceal-sweep`` end to end on the real closed loop (tiny grid), and its method checks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lefo

from lefo.cli import main
from lefo.errors import ConfigError
from lefo.realtime.sweep import usable_methods


def test_conceal_sweep_command_closed_loop(tmp_path, capsys):
    out = tmp_path / "sweep"
    rc = main(["conceal-sweep", "--datasets", "tapping_max_stiffness_z", "--rates", "0.1", "--bursts", "5", "20",
               "--seeds", "2", "--duration", "1.5", "--jobs", "1", "--methods", "hold", "--out", str(out), "--quiet"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "concealment sweep (closed-loop)" in printed
    data = json.loads((out / "sweep.json").read_text())
    assert data["mode"] == "closed-loop" and data["config"]["seeds"] == [0, 1]
    assert len(data["rows"]) == 2 * 2 * 2 * 2  # bursts × seeds × transports (plain, ack) × sides
    assert all(r["ratio_position"] in (1.0, None) for r in data["rows"])  # hold over hold
    # the closed loop: the loss-free reference and the lossy run differ, so the operator felt something else
    assert any(r["felt_force_rmse_n"] > 0 for r in data["loops"])
    md = (out / "sweep.md").read_text()
    assert md.startswith("# Concealment sweep (closed-loop)") and "Made by `lefo conceal-sweep" in md
    assert {p.name for p in out.iterdir()} >= {"sweep.json", "sweep.csv", "loops.csv", "sweep.md",
                                               "sweep_ratio.png", "sweep_horizon.png", "sweep_passivity.png"}


def test_named_method_that_cannot_conceal_is_an_error():
    with pytest.raises(ConfigError, match="lefo"):
        usable_methods("closed-loop", "holding", ("lefo",))
    with pytest.raises(ConfigError, match="unknown method"):
        usable_methods("closed-loop", "holding", ("nope",))


def test_bad_arguments_are_named():
    proc = subprocess.run([sys.executable, "-m", "lefo", "conceal-sweep", "--out", "x", "--rates", "2.0",
                           "--methods", "hold", "--datasets", "holding"], capture_output=True, text=True)
    assert proc.returncode == 2 and "loss rate 2.0" in proc.stderr and "Traceback" not in proc.stderr


def test_one_fit_per_receiver_view_shared_by_transports():
    """Plain and ack with keep-alives deliver the same updates at 0 % loss: one fit serves both, and
    it is the fit of that transport's own loss-free run; refresh's view differs and gets its own."""
    from lefo.conceal.fitting import fit_on_loop
    from lefo.conceal.loop import closed_loop_run
    from lefo.network.transport import TransportConfig
    from lefo.realtime import sweep as rs

    ds = "tapping_max_stiffness_z"
    keys = {tr: rs._view_key(rs._fit_loop(ds, tr), "human") for tr in ("plain", "ack:keepalive_ms=1", "refresh")}
    assert keys["plain"] == keys["ack:keepalive_ms=1"] != keys["refresh"]
    shared = rs._kernel("closed-loop", ds, "kalman", "human", 0.5, transport="plain")
    assert rs._kernel("closed-loop", ds, "kalman", "human", 0.5, transport="ack:keepalive_ms=1") is shared
    own = closed_loop_run(ds, None, seed=rs.FIT_SEED, duration=rs.fit_duration(ds), loss="none",
                          transport=TransportConfig.parse("ack:keepalive_ms=1"))
    fresh = fit_on_loop("kalman", "human", own, 0.5, anchor_stride=rs.FIT_LENGTHS)
    for a in ("ip", "fp", "wp"):
        np.testing.assert_array_equal(getattr(shared, a), getattr(fresh, a))


TUE = Path(lefo.__file__).parent / "data" / "tue_1dof"


def test_conceal_sweep_replays_a_folder_of_trials(tmp_path, capsys):
    """--trace FOLDER --map: the eight TU/e trials joined (each receiver restarts at each trial)."""
    out = tmp_path / "tue"
    rc = main(["conceal-sweep", "--trace", str(TUE), "--map", str(TUE / "mapping.toml"), "--rates", "0.1",
               "--bursts", "5", "--seeds", "2", "--methods", "hold,extrapolation", "--out", str(out), "--quiet",
               "--jobs", "1"])
    assert rc == 0 and "concealment sweep (replay)" in capsys.readouterr().out
    data = json.loads((out / "sweep.json").read_text())
    assert data["mode"] == "replay" and data["config"]["transports"] == ["per-sample"] and not data["loops"]
    assert {r["method"] for r in data["rows"]} == {"hold", "extrapolation"} and len(data["rows"]) == 2 * 2 * 2
    assert all(r["ratio_position"] == 1.0 for r in data["rows"] if r["method"] == "hold")
    assert (out / "sweep.md").read_text().startswith("# Concealment sweep (replay)")
