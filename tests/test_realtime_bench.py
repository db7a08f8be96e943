"""``lefo bench``: every path is timed for both networks and agrees with PyTorch (no timing asserts)."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from lefo.cli import main
from lefo.realtime.bench import packet_costs, run_bench, time_calls

# onnx/onnxruntime are the extra lefo[bench]; without it run_bench says so (tests/test_optional.py)
needs_bench = pytest.mark.skipif(any(importlib.util.find_spec(m) is None for m in ("onnx", "onnxruntime")),
                                 reason="needs the extra lefo[bench] (pip install 'lefo[bench]')")


def test_time_calls_counts_every_call():
    calls = []
    ns = time_calls(lambda: calls.append(1), repeats=50, warmup=5)
    assert ns.shape == (50,) and len(calls) == 55 and (ns >= 0).all()


@needs_bench
def test_bench_paths_and_agreement():
    result = run_bench(repeats=100, seed=1)
    paths = {"stream tick", "prepared commit", "lean predict", "lean forward", "numpy", "onnxruntime", "torch eager", "call floor"}
    for side in ("human", "robot"):
        rows = {r.path: r for r in result.rows if r.side == side}
        assert set(rows) == paths
        for name in ("lean forward", "numpy", "onnxruntime"):  # same network output as PyTorch
            assert rows[name].max_abs_diff < 1e-4
        assert rows["torch eager"].ratio_vs_torch == 1.0
        assert all(r.median_us > 0 and r.p99_us >= r.median_us for r in rows.values())
    assert result.floors["human"]["dense_macs"] == 180 * 100 + 11 * 100 * 100 + 100 * 9
    assert result.floors["robot"]["dense_macs"] == 180 * 100 + 7 * 100 * 100 + 100 * 9
    assert "freshly initialised" in result.source and result.gemm_gflops > 0
    assert "flop floor" in result.to_text() and "HMAC-SHA-256 tagged" in result.to_text()
    assert set(result.packets) == {"crc_only", "hmac_sha256", "ratio"}
    assert np.isfinite(json.dumps(result.to_json(), allow_nan=True).count("median_us"))


@needs_bench
def test_bench_command_json(capsys):
    assert main(["bench", "--repeats", "50", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {r["side"] for r in out["rows"]} == {"human", "robot"}


def test_packet_costs_time_both_forms():
    costs = packet_costs(200)
    for name in ("crc_only", "hmac_sha256"):
        assert 0 < costs[name]["median_us"] <= costs[name]["p99_us"]
    assert costs["ratio"] == costs["hmac_sha256"]["median_us"] / costs["crc_only"]["median_us"]
