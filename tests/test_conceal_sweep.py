"""The concealment sweep engine, tables and figures on a synthetic runner with known ratios."""

from __future__ import annotations

import csv
import math
import io
import json

import numpy as np
import pytest

from lefo.conceal.sweep import SweepConfig, run_sweep, sweep_cells
from lefo.conceal.sweep_figures import figures
from lefo.conceal.sweep_report import markdown, write_sweep
from lefo.conceal.sweep_tables import best_method, csv_text, goal_lines, mean_over_sources, to_json
from lefo.errors import ConfigError

from _loopruns import synthetic_runner

CONFIG = SweepConfig(mode="closed-loop", sources=("tapping_max_stiffness_z", "horizontal_movement_fast"),
                     methods=("good", "worse"), rates=(0.05, 0.10), bursts=(1.0, 5.0, 20.0), seeds=(0, 1))


@pytest.fixture(scope="module")
def result():
    return run_sweep(CONFIG, synthetic_runner)


def test_grid_and_hold_added():
    assert CONFIG.methods == ("hold", "good", "worse")
    cells = sweep_cells(CONFIG)
    assert len(cells) == 2 * 2 * 2 * 3
    with pytest.raises(ConfigError, match="loss rate"):
        SweepConfig(mode="closed-loop", sources=("a",), methods=("hold",), rates=(10.0,))
    with pytest.raises(ConfigError, match="mode"):
        SweepConfig(mode="open", sources=("a",), methods=("hold",))


def test_ratios_are_the_known_factors(result):
    for r in result.rows:
        for g in ("position", "velocity", "force"):
            assert r[f"ratio_{g}"] == pytest.approx({"hold": 1.0, "good": 0.3, "worse": 1.2}[r["method"]])
    v, n = mean_over_sources(result.rows, "ratio_force", method="good", side="human", rate=0.10, burst=20.0,
                             transport="default")
    assert v == pytest.approx(0.3) and n == 2
    assert len(result.rows) == 24 * 3 * 2 and len(result.loops) == 24 * 3


def test_horizon_pooled_is_linear_in_k(result):
    rmse, count = result.horizon_rmse("human", "worse", 0.10, 20.0, "default")
    assert count[:20].min() > 0  # (runs that touch merge into longer ones)
    for k in np.flatnonzero(count) + 1:
        assert rmse[k - 1, 2] == pytest.approx(1.2e-3 * k)


def test_goal_lines_pass_and_fail_with_numbers(result):
    assert best_method(result, "human", "default") == "good"
    lines = goal_lines(result)
    text = "\n".join(lines)
    assert "best method good" in text
    assert "PASS  human side, good, 10% loss, burst 5, position RMSE / hold (mean of 2) <= 0.4: 0.300" in text
    assert "FAIL" not in "\n".join(ln for ln in lines if "RMSE / hold (mean" in ln)
    assert "FAIL  human side, good, tapping_max_stiffness_z, burst 20, force RMSE / hold <= 0.2: 0.300" in text
    # JND of force on the contact dataset: good errs less than hold, so it is within the JND more often
    assert any("tapping_max_stiffness_z, burst 20, force JND fraction above hold's" in ln for ln in lines)


def test_worse_fails_never_worse():
    cfg = SweepConfig(mode="closed-loop", sources=("holding",), methods=("worse",), rates=(0.10,),
                      bursts=(5.0, 20.0), seeds=(0,))
    lines = goal_lines(run_sweep(cfg, synthetic_runner))
    assert any(ln.strip().startswith("FAIL") and "never above 1.05" in ln and ln.endswith("1.200") for ln in lines)


def test_outputs_markdown_csv_json_figures(result):
    md = markdown(result, note="Made by `test`.")
    assert md.startswith("# Concealment sweep (closed-loop)") and "Mode: **closed-loop**" in md
    assert "| good | " in md and "0.30 / 0.30 / 0.30" in md
    # headline: per side and method at 10 % loss, bursts 1 / 5 / 20; worse's felt force is its own over hold's
    assert "| robot | worse | 1.20 / 1.20 / 1.20 | 1.20 / 1.20 / 1.20 | 1.20 / 1.20 / 1.20 |" in md
    rows = list(csv.DictReader(io.StringIO(csv_text(result.rows))))
    assert len(rows) == len(result.rows) and rows[0]["method"] == "hold"
    json.dumps(to_json(result), allow_nan=False)
    figs = figures(result)
    assert set(figs) == {"sweep_ratio.png", "sweep_horizon.png", "sweep_passivity.png"}
    assert all(b[:8] == b"\x89PNG\r\n\x1a\n" for b in figs.values())


def test_replay_mode_has_no_loop_rows():
    cfg = SweepConfig(mode="replay", sources=("trace.csv",), methods=("good",), rates=(0.10,), bursts=(5.0,),
                      seeds=(0,))
    res = run_sweep(cfg, synthetic_runner)
    assert res.loops == [] and "sweep_passivity.png" not in figures(res)
    assert "Mode: **replay**" in markdown(res)


def test_parallel_equals_serial():
    cfg = SweepConfig(mode="closed-loop", sources=("a", "b"), methods=("good",), rates=(0.10,), bursts=(5.0,),
                      seeds=(0,))
    assert run_sweep(cfg, synthetic_runner, jobs=2).rows == run_sweep(cfg, synthetic_runner, jobs=1).rows


def test_transport_table_and_goals(tmp_path):
    cfg = SweepConfig(mode="closed-loop", sources=("holding",), methods=("good",), rates=(0.10,), bursts=(5.0, 20.0),
                      seeds=(0,), transports=("plain", "model"))
    res = run_sweep(cfg, synthetic_runner)
    md = markdown(res, default_transport="model")
    # per direction of 600 ticks at 1 kHz: 100 updates, 2 re-sends, 1 keep-alive, 2 acks = 105 packets, both
    # directions: 2 × 100 / 0.6 s = 333.3 updates /s …; 105 / 100 over plain, 105 / 600 of every sample
    assert "| model | 20 | 333.3 | 6.7 | 3.3 | 6.7 | 350.0 | 1.050 | 0.175 | 1.020 | 12 |" in md
    assert "| plain | 5 | 333.3 | 0.0 | 0.0 | 0.0 | 333.3 | 1.000 | 0.167 | 1.000 | 500 |" in md
    # the trade-off table: packets over plain, phantom, felt force with hold over plain + hold's (same runs: 1)
    assert "| model | 20 | 1.050 | 12 | 1.000 | good: 0.30 / 0.30 / 0.30 | good: 0.30 / 0.30 / 0.30 |" in md
    assert "PASS  transport model, 10% loss, burst 20: longest phantom (ms, worst run, any method) <= 20: 12.000" in md
    assert "PASS  transport model, burst 5: packets (headers included) / plain deadband's <= 1.1: 1.050" in md
    assert "PASS  transport model, burst 5: data packets / plain deadband's <= 1.1: 1.020" in md
    paths = write_sweep(res, tmp_path / "out", note="Made by `test`.", default_transport="model")
    assert {"sweep.json", "sweep.csv", "loops.csv", "sweep.md", "sweep_ratio.png"} <= set(paths)
    assert json.loads((tmp_path / "out" / "sweep.json").read_text())["mode"] == "closed-loop"
    assert not list((tmp_path / "out").glob(".*tmp"))


def test_json_round_trip(result):
    from lefo.conceal.sweep_tables import from_json

    back = from_json(json.loads(json.dumps(to_json(result), allow_nan=False)))
    assert back.config == result.config
    assert markdown(back) == markdown(result)
    a, ca = back.horizon_rmse("robot", "good", 0.10, 5.0, "default")
    b, cb = result.horizon_rmse("robot", "good", 0.10, 5.0, "default")
    np.testing.assert_allclose(a, b, equal_nan=True) and np.testing.assert_array_equal(ca, cb)


def test_report_section_from_merged_cells():
    from lefo.reproduce.conceal_section import conceal_csv_rows, conceal_figures, conceal_items, merge_conceal
    from lefo.reproduce.tables import Table

    parts = []
    for src in ("holding", "shearing"):  # one reproduce cell per dataset
        cfg = SweepConfig(mode="closed-loop", sources=(src,), methods=("good",), rates=(0.10,), bursts=(5.0, 20.0),
                          seeds=(0,))
        parts.append(json.loads(json.dumps(to_json(run_sweep(cfg, synthetic_runner)))))
    merged = merge_conceal(parts)
    assert list(merged["config"]["sources"]) == ["holding", "shearing"] and merged["mode"] == "closed-loop"
    items = conceal_items(merged)
    goals = items[0]
    assert isinstance(goals, Table) and goals.title.startswith("concealment goals (issue 11), closed-loop")
    assert ["human", "good", "PASS"] == goals.rows[0][:3] and goals.rows[0][4] == "0.300"
    assert {"conceal_ratio.png", "conceal_horizon.png", "conceal_passivity.png"} <= {i for i in items if isinstance(i, str)}
    assert set(conceal_figures(merged)) == {"conceal_ratio.png", "conceal_horizon.png", "conceal_passivity.png"}
    csv_rows = conceal_csv_rows(merged)
    good = [r for r in csv_rows if r["method"] == "good" and r["metric"] == "ratio_force"]
    assert len(good) == 2 * 2 * 2 and all(r["mean"] == pytest.approx(0.3) for r in good)
    assert conceal_items(None) == [] and merge_conceal([]) is None


def test_a_goal_line_also_gives_the_mean_where_the_signal_varies():
    """Where hold is exact on a group for every seed (the force in free air: 0 throughout), its
    ratio is 0 / 0 = 1; the goal line also gives the mean over the other sources."""
    from lefo.conceal.sweep_tables import _where_varying

    def row(src, method, rmse, ratio):
        return {"source": src, "method": method, "side": "human", "rate": 0.1, "burst": 5.0, "transport": "x",
                "rmse_force": rmse, "ratio_force": ratio}

    rows = [row("air", "hold", 0.0, 1.0), row("air", "m", 0.0, 1.0), row("tap", "hold", 0.2, 1.0),
            row("tap", "m", 0.06, 0.3), row("drag", "hold", 0.1, 1.0), row("drag", "m", 0.05, 0.5)]
    where = dict(side="human", transport="x", rate=0.1, burst=5.0)
    assert _where_varying(rows, "force", "m", **where) == "; 0.400 over the 2 where it varies"
    assert mean_over_sources(rows, "ratio_force", method="m", **where) == (pytest.approx(0.6), 3)
    assert _where_varying(rows[2:], "force", "m", **where) == ""  # every source varies: nothing added


def _never_rows(force_b0: float) -> list[dict]:
    """Rows of one method on two sources, 10 % loss, burst 5, two seeds; hold's force RMSE 0 on
    source b, seed 0, where the method's is force_b0 (ratio x / 0)."""
    rows = []
    for src, seed, pos, frc, rmse_f in (("a", 0, 1.02, 0.5, 0.1), ("a", 1, 1.04, 0.5, 0.1),
                                         ("b", 0, 0.5, math.inf if force_b0 else 1.0, force_b0),
                                         ("b", 1, 0.5, 0.5, 0.1)):
        rows.append({"source": src, "seed": seed, "rate": 0.10, "burst": 5.0, "method": "m", "side": "human",
                     "transport": "t", "ratio_position": pos, "ratio_velocity": 0.5, "ratio_force": frc,
                     "rmse_position": 1e-4, "rmse_velocity": 1e-3, "rmse_force": rmse_f})
    return rows


def test_never_worse_names_the_cells_where_hold_was_exact_and_the_error_there():
    from lefo.conceal.sweep import SweepResult
    from lefo.conceal.sweep_tables import _never_worse

    cfg = SweepConfig(mode="closed-loop", sources=("a", "b"), methods=("m",), rates=(0.10,), bursts=(5.0,), seeds=(0, 1))
    sel = dict(method="m", side="human", transport="t")
    goal = _never_worse(SweepResult(cfg, _never_rows(0.0021), [], {}, {}), sel)
    assert not goal.passed and goal.value == pytest.approx(1.03)  # the worst finite: a's position
    assert "(worst: a, 10% loss, burst 5, position; and 1 cell where hold was exact on a seed and the method " \
           "was not, its RMSE there at most: force 0.0021 N)" in goal.text
    both_exact = _never_worse(SweepResult(cfg, _never_rows(0.0), [], {}, {}), sel)  # 0 / 0: counted 1
    assert both_exact.passed and both_exact.value == pytest.approx(1.03) and "exact" not in both_exact.text
