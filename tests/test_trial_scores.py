"""Scores per trial of a recording joined from trials: closed forms on synthetic runs, and the
sweep's per-trial rows, table and lines against known factors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lefo.conceal.run import LoopRun
from lefo.conceal.sweep import SweepConfig, run_sweep
from lefo.conceal.sweep_report import markdown, write_sweep
from lefo.conceal.sweep_tables import from_json, to_json, trial_lines, trial_table
from lefo.conceal.yardsticks import receiver_yardsticks, yardsticks
from lefo.trace import Trace

from _loopruns import FACTORS, loop_run, receiver, synthetic_runner

SEGMENTS = [{"trial": "a_free", "start": 0, "stop": 300}, {"trial": "b_wall", "start": 300, "stop": 600}]


def _two_trials(err_a: float, err_b: float):
    n = 600
    true = np.zeros((n, 9))
    true[:, 0] = np.linspace(0.0, 0.01, n)
    concealed = np.zeros(n, dtype=bool)
    concealed[[10, 11, 12, 100, 200]] = True       # 5 rows in trial a
    concealed[[310, 320, 321, 400, 401, 402, 500]] = True  # 7 rows in trial b
    err = np.where(np.arange(n)[:, None] < 300, err_a, err_b) * np.ones((1, 9))
    return true, concealed, err


def test_trial_rmse_is_the_closed_form_and_pooled_is_their_mix():
    true, concealed, err = _two_trials(0.1, 0.3)
    rr = receiver("human", "m", true, err, concealed)
    trace = Trace(np.arange(600) / 1000.0, true, true, params={"segments": SEGMENTS})
    y = receiver_yardsticks(rr, trials=trace.trials())
    a, b = y.trials
    assert (a.trial, a.start, a.stop, a.rows_concealed) == ("a_free", 0, 300, 5)
    assert (b.trial, b.start, b.stop, b.rows_concealed) == ("b_wall", 300, 600, 7)
    for g in ("position", "velocity", "force"):
        assert a.rmse[g] == pytest.approx(0.1) and b.rmse[g] == pytest.approx(0.3)
        assert y.rmse_concealed[g] == pytest.approx(math.sqrt((5 * 0.01 + 7 * 0.09) / 12))
    # one piece: no per-trial scores (the pooled ones are the trial's)
    assert receiver_yardsticks(rr).trials == ()
    assert receiver_yardsticks(rr, trials=(("only", 0, 600),)).trials == ()


def test_trace_trials_follow_a_slice():
    trace = Trace(np.arange(600) / 1000.0, np.zeros((600, 9)), np.zeros((600, 9)),
                  params={"segments": SEGMENTS[::-1]})
    assert trace.trials() == (("a_free", 0, 300), ("b_wall", 300, 600))
    assert trace.slice(250, 400).trials() == (("a_free", 0, 50), ("b_wall", 50, 150))
    assert trace.slice(0, 200).trials() == (("a_free", 0, 200),)
    plain = Trace(np.arange(10) / 1000.0, np.zeros((10, 9)), np.zeros((10, 9)))
    assert plain.trials() == ()


def test_a_trial_with_no_concealed_row_is_nan_not_zero():
    true, concealed, err = _two_trials(0.1, 0.3)
    concealed[300:] = False
    y = receiver_yardsticks(receiver("human", "m", true, err, concealed),
                            trials=(("a", 0, 300), ("b", 300, 600)))
    assert y.trials[1].rows_concealed == 0 and math.isnan(y.trials[1].rmse["force"])


#: in the second trial every method but hold errs this many times more
TRIAL_B_FACTOR = 2.0


def trial_runner(cell, method: str) -> LoopRun:
    """synthetic_runner's replay with the rows split into two trials, the second one harder for
    every method (its error × TRIAL_B_FACTOR; hold's unchanged)."""
    run = synthetic_runner(cell, method)
    n = len(run.trace)
    params = {"segments": [{"trial": "first", "start": 0, "stop": n // 2},
                           {"trial": "second", "start": n // 2, "stop": n}]}
    scale = np.where(np.arange(n) >= n // 2, TRIAL_B_FACTOR if method != "hold" else 1.0, 1.0)[:, None]
    recs = {}
    for side, rr in run.receivers.items():
        used = rr.true + (rr.used - rr.true) * scale
        recs[side] = dataclasses.replace(rr, used=used)
    return LoopRun(mode=run.mode, trace=dataclasses.replace(run.trace, params=params), receivers=recs,
                   reference=run.reference, transport=run.transport, boundary=run.boundary, config=run.config)


CONFIG = SweepConfig(mode="replay", sources=("joined.csv",), methods=("good", "worse"), rates=(0.10,),
                     bursts=(5.0, 20.0), seeds=(0, 1))


@pytest.fixture(scope="module")
def result():
    return run_sweep(CONFIG, trial_runner)


def test_sweep_trial_rows_are_the_known_factors(result):
    assert result.trials
    for r in result.trials:
        f = FACTORS[r["method"]] * (TRIAL_B_FACTOR if (r["trial"] == "second" and r["method"] != "hold") else 1.0)
        for g in ("position", "velocity", "force"):
            assert r[f"ratio_{g}"] == pytest.approx(f)
    # 2 seeds × 2 bursts × 3 methods × 2 sides × 2 trials
    assert len(result.trials) == 2 * 2 * 3 * 2 * 2


def test_trial_table_and_lines(result):
    header, body = trial_table(result, "human", "default", "good", 0.10)
    assert header == ["trial", "10% / 5", "10% / 20"]
    assert body == [["first", "0.30 / 0.30 / 0.30", "0.30 / 0.30 / 0.30"],
                    ["second", "0.60 / 0.60 / 0.60", "0.60 / 0.60 / 0.60"]]
    lines = trial_lines(result, "robot", "default", "worse", 0.10)

    def pooled(method: str, group: str) -> float:  # the second trial's RMSE over both seeds, by hand
        rs = [r for r in result.trials if r["method"] == method and r["side"] == "robot" and r["burst"] == 5.0
              and r["trial"] == "second"]
        return math.sqrt(sum(r[f"rmse_{group}"] ** 2 * r["rows_concealed"] for r in rs)
                         / sum(r["rows_concealed"] for r in rs))

    worst = {g: f"(worst 2.40: {pooled('worse', g):.2g} against hold's {pooled('hold', g):.2g} {u})"
             for g, u in (("position", "m"), ("velocity", "m/s"), ("force", "N"))}
    assert pooled("worse", "force") == pytest.approx(2.4 * pooled("hold", "force"))
    assert lines[0] == ("robot side, worse, 10% loss, burst 5: position below hold on 0 of 2 trials, above 1.05 × on 2 "
                        f"{worst['position']}; velocity below hold on 0 of 2 trials, above 1.05 × on 2 "
                        f"{worst['velocity']}; force below hold on 0 of 2 trials, above 1.05 × on 2 {worst['force']}")


def test_report_json_and_csv_carry_the_trials(result, tmp_path):
    md = markdown(result)
    assert "## Per trial, transport default" in md and "| second | 0.60 / 0.60 / 0.60 |" in md
    back = from_json(to_json(result))
    assert back.trials == result.trials
    files = write_sweep(result, tmp_path)
    text = files["trials.csv"].read_text().splitlines()
    assert text[0].startswith("source,seed,transport,rate,burst,method,side,trial,trial_start,trial_rows")
    assert len(text) == 1 + len(result.trials)


def test_closed_loop_has_no_trial_rows():
    true, concealed, err = _two_trials(0.1, 0.1)
    run = loop_run(true, true, {"human": receiver("human", "m", true, err, concealed)})
    assert yardsticks(run).receivers[0].trials == ()


def test_a_trial_pools_its_seeds_before_the_ratio():
    """Seed 1's loss runs fell where the signal stood still (hold's error 1e-3): the trial's ratio is
    the pooled RMSE over hold's, √((1 + 1) / (4 + 1e-6)), not the mean of 0.5 and 1000."""
    from lefo.conceal.sweep import SweepResult

    cfg = SweepConfig(mode="replay", sources=("s",), methods=("m",), rates=(0.10,), bursts=(5.0,), seeds=(0, 1))
    key = {"source": "s", "transport": "default", "rate": 0.10, "burst": 5.0, "side": "human", "trial": "t",
           "trial_start": 0, "trial_rows": 100, "rows_concealed": 10}
    rmse = {("hold", 0): 2.0, ("hold", 1): 1e-3, ("m", 0): 1.0, ("m", 1): 1.0}
    trials = [{**key, "seed": seed, "method": m, **{f"rmse_{g}": rmse[(m, seed)] for g in ("position", "velocity", "force")}}
              for m in ("hold", "m") for seed in (0, 1)]
    res = SweepResult(config=cfg, rows=[], loops=[], horizon_sq={}, horizon_count={}, trials=trials)
    assert trial_table(res, "human", "default", "m", 0.10)[1] == [["t", "0.71 / 0.71 / 0.71"]]
