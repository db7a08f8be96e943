"""``lefo conceal-sweep`` end to end on the real closed loop (tiny grid), and its method checks."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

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
