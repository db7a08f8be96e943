"""Smoke tests of ``lefo bound`` and ``lefo bound-sweep`` on a short trace, and the sweep library."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lefo.bound.sweep import SweepSetting, run_sweep
from lefo.io import write_trace
from lefo.model.config import TrainConfig

from test_bound_verify import synthetic_trace

TINY = ["--depth", "2", "--width", "8", "--window", "4", "--iterations", "1", "--train-steps", "4"]


def _lefo(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lefo", *args], capture_output=True, text=True, timeout=240)


@pytest.fixture(scope="module")
def trace_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bound") / "short.csv"
    write_trace(synthetic_trace(n=2000, seed=5), path)
    return path


def test_bound_command_writes_json_and_figure(trace_file, tmp_path):
    out = tmp_path / "out"
    proc = _lefo("bound", "--trace", str(trace_file), *TINY, "--segment-len", "150", "--update-steps", "2",
                 "--max-segments", "3", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    payload = json.loads(proc.stdout)
    for side in ("human", "robot"):
        res = payload["sides"][side]
        holds = res["steps"]["holds"]
        assert len(holds) == 3
        assert res["summary"]["fraction_held"] == pytest.approx(np.mean(holds))
    written = json.loads((out / f"bound_{payload['trace']}.json").read_text())
    assert written == payload
    png = out / f"bound_verification_{payload['trace']}.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob("*.lefo-tmp"))


def test_bound_command_reports_a_too_short_trace(trace_file):
    proc = _lefo("bound", "--trace", str(trace_file), *TINY, "--segment-len", "5000")
    assert proc.returncode == 2
    assert "segment" in proc.stderr and "Traceback" not in proc.stderr


def test_bound_sweep_command_prints_summary(trace_file, tmp_path):
    proc = _lefo("bound-sweep", "--trace", str(trace_file), *TINY, "--segment-len", "300", "--epochs", "1",
                 "--settings", "2", "--jobs", "1", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert "bound held for" in proc.stdout
    data = json.loads(next(tmp_path.glob("bound_sweep_*.json")).read_text())
    assert len(data["points"]) == 2
    assert next(tmp_path.glob("bound_parameter_space_*.png")).stat().st_size > 0


@pytest.mark.slow  # spawns two worker processes (each imports torch)
def test_sweep_in_parallel_processes_equals_serial():
    trace = synthetic_trace(n=2000, seed=6)
    base = TrainConfig(window=4, human_depth=2, robot_depth=2, width=8)
    settings = [SweepSetting("a", epochs=1), SweepSetting("b", dropout=0.0, lr=0.003, lr_decay=0.5, batch_size=16, epochs=2)]
    serial = run_sweep(trace, settings, jobs=1, side="robot", segment_len=300, base=base)
    parallel = run_sweep(trace, settings, jobs=2, side="robot", segment_len=300, base=base)
    for p, q in zip(serial.points, parallel.points):
        assert p["name"] == q["name"]
        for key in ("lambda_max", "step_sq", "actual", "first_order", "second_order", "bound"):
            assert p[key] == pytest.approx(q[key], rel=1e-9, abs=1e-15), key
        assert np.isfinite([p["lambda_max"], p["step_sq"], p["actual"]]).all()
        assert p["holds"] == (p["actual"] <= p["bound"])
    assert serial.fraction_held == pytest.approx(np.mean([p["holds"] for p in serial.points]))


def test_bound_command_updates_loaded_checkpoints_without_changing_them(trace_file, tmp_path):
    from lefo.io import read_trace
    from lefo.model.checkpoint import load_checkpoint, save_checkpoint

    from test_bound_verify import make_predictor

    trace = read_trace(trace_file)
    folders = []
    for side in ("human", "robot"):
        folder = tmp_path / side
        save_checkpoint(make_predictor(trace, side, "lefo", depth=2, seed=7), folder)
        folders += ["--checkpoint", str(folder)]
    before = (tmp_path / "human" / "weights.safetensors").read_bytes()
    proc = _lefo("bound", "--trace", str(trace_file), *folders, "--segment-len", "200", "--update-steps", "2",
                 "--max-segments", "2", "--json")
    assert proc.returncode == 0, proc.stderr
    payload = json.loads(proc.stdout)
    assert payload["sides"]["human"]["n_params"] == sum(
        p.numel() for p in load_checkpoint(tmp_path / "human").network.parameters())
    assert len(payload["sides"]["robot"]["steps"]["holds"]) == 2
    assert (tmp_path / "human" / "weights.safetensors").read_bytes() == before
