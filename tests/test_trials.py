"""Datasets of many trials: splits by trial, history that never crosses a trial, what is scored."""

import json
from pathlib import Path

import numpy as np
import pytest

from lefo.cli import main
from lefo.errors import ConfigError
from lefo.features import FEATURES
from lefo.io.mapped import read_mapped
from lefo.io.mapping import parse_mapping
from lefo.metrics import masked, rmse, scored_features
from lefo.scored import score_part
from lefo.trials import group_rows, join_trials
from lefo.windows import WindowSpec

from lefo.trace import Trace

MAPPING = {
    "format": "lefo-mapping", "version": 1, "time": {"column": "t", "unit": "s"},
    "trials": {"pattern": "*.csv", "condition": "^(?P<condition>[a-z]+)"},
    "human": {"position_x": {"column": "xh"}, "velocity_x": {"column": "vh"}, "force_x": {"column": "fh"},
              "absent": [f for f in FEATURES if f not in ("position_x", "velocity_x", "force_x")]},
    "robot": {"position_x": {"column": "xr"}, "force_x": {"column": "fr"},
              "absent": [f for f in FEATURES if f not in ("position_x", "force_x")]},
}
NAMES = ("foam1", "foam2", "free1", "rigid1", "rigid2")


def trial(name: str, n: int, k: int) -> Trace:
    """A trial whose every value says which trial and row it is (trial k, row i → k·1000 + i)."""
    t = np.arange(n) / 1000.0
    human = np.zeros((n, 9))
    robot = np.zeros((n, 9))
    code = k * 1000.0 + np.arange(n)
    human[:, 0], human[:, 3], human[:, 6] = code, np.sin(code), 2.0  # force constant in every trial
    robot[:, 0], robot[:, 6] = code + 0.5, np.cos(code)
    present = {"human": ["position_x", "velocity_x", "force_x"], "robot": ["position_x", "force_x"]}
    return Trace(t, human, robot, name=name,
                 params={"present": present, "condition": name.rstrip("0123456789"), "trial": name})


def trials(n: int = 200) -> list[Trace]:
    return [trial(name, n + 10 * k, k) for k, name in enumerate(NAMES)]


def mapping(**split):
    return parse_mapping({**MAPPING, "split": split}, "test.toml")


def test_split_by_seed_is_deterministic_and_uses_every_trial():
    a = join_trials(trials(), mapping(mode="trials", seed=3))
    b = join_trials(trials(), mapping(mode="trials", seed=3))
    parts = a.params["split"]
    assert parts == b.params["split"]
    assert sorted(parts["train"] + parts["validation"] + parts["test"]) == sorted(NAMES)
    assert (len(parts["train"]), len(parts["validation"]), len(parts["test"])) == (3, 1, 1)
    others = {tuple(join_trials(trials(), mapping(mode="trials", seed=s)).params["split"]["test"]) for s in range(8)}
    assert len(others) > 1  # the seed matters


def test_named_split_puts_whole_trials_in_their_parts():
    m = mapping(mode="trials", train=["foam1", "rigid1", "free1"], validation=["foam2"], test=["rigid2"])
    ds = join_trials(trials(), m)
    train, val, test = ds.split()
    codes = {p: set((x[:, 0] // 1000).astype(int)) for p, x in (("train", train.human), ("val", val.human),
                                                                 ("test", test.human))}
    assert codes == {"train": {0, 2, 3}, "val": {1}, "test": {4}}
    assert len(test) == 240 and test.params["segments"][0]["trial"] == "rigid2"
    with pytest.raises(ConfigError, match="split.test: trial 'rigid3' is not in the folder"):
        join_trials(trials(), mapping(mode="trials", train=["foam1"], validation=["foam2"], test=["rigid3"]))


def test_chronological_split_keeps_every_trial_in_every_part():
    ds = join_trials(trials(), mapping())
    a, b = ds.split_indices()
    test = ds.split()[2]
    assert set((test.human[:, 0] // 1000).astype(int)) == set(range(5))
    # each trial's test piece is its own last 20 %, in order
    first = trials()[0]
    fb = first.split_indices()[1]
    np.testing.assert_array_equal(test.human[:len(first) - fb, 0], first.human[fb:, 0])


def test_no_window_reaches_across_a_trial():
    ds = join_trials(trials(), mapping(mode="trials", seed=0))
    for side in ("human", "robot"):
        spec = WindowSpec(side, window=7)
        win = spec.build_trace(ds)
        assert len(win) == len(ds) - sum(7 for _ in ds.params["segments"])
        # every row of a kept window (and its target) comes from one trial: the code's thousands
        rows = np.concatenate([win.human[:, :, 0], win.robot[:, :, 0] - 0.5,
                               (win.target[:, 0] - (0.5 if side == "human" else 0))[:, None]], axis=1)
        assert np.all((rows // 1000) == (rows[:, :1] // 1000))
    plain = WindowSpec("robot", window=7).build(ds.human, ds.robot)
    assert len(plain) > len(win)  # without the rule, some windows would mix trials


def test_scored_rows_features_and_groups():
    ds = join_trials(trials(), mapping())
    _, b = ds.split_indices()
    true = ds.robot[b:]
    pred = true + 0.1
    names = ("rmse", "accuracy")
    part = score_part(pred, ds, "robot", b, 5, names)
    assert part.absent == [f for f in FEATURES if f not in ("position_x", "force_x")]
    assert part.metrics["rmse"][0] == pytest.approx(0.1) and np.isnan(part.metrics["rmse"][1])
    assert part.rows == len(true) - 5 * 5  # five test pieces, five warm-up rows each
    # predictions on the warm-up rows (history in another trial) are never scored ...
    warm = ~ds.continuous_rows(5)[b:]
    bad = pred.copy()
    bad[warm] += 100.0
    again = score_part(bad, ds, "robot", b, 5, names).metrics
    for k in names:
        np.testing.assert_array_equal(again[k], part.metrics[k])
    # ... the others are
    moved = pred.copy()
    moved[np.flatnonzero(~warm)[:3]] += 1.0
    assert score_part(moved, ds, "robot", b, 5, names).metrics["rmse"][0] != part.metrics["rmse"][0]
    # the human force is constant: listed, not scored
    hp = score_part(ds.human[b:] + 0.1, ds, "human", b, 5, names)
    assert hp.constant == ["force_x"] and np.isnan(hp.metrics["accuracy"][6])
    # per condition: the rows of that condition's test pieces
    rigid = group_rows(ds, b)["condition"]["rigid"]
    keep = rigid[~warm[rigid]]
    expected = rmse(pred[keep, 6], true[keep, 6])[0]
    assert part.groups["condition"]["rigid"]["rmse"][6] == pytest.approx(expected)
    assert set(part.groups["trial"]) == set(NAMES)


def test_scored_features_known_answers():
    true = np.array([[0.0, 1.0, 5.0], [0.0, 2.0, 5.0], [np.nan, 3.0, 9.0]])
    assert scored_features(true).tolist() == [False, True, False]  # the NaN row is not evaluated
    assert scored_features(true, [True, False, True]).tolist() == [False, False, False]
    np.testing.assert_array_equal(masked([1.0, 2.0, 3.0], np.array([True, False, True])), [1.0, np.nan, 3.0])


def test_slice_recounts_segments():
    ds = join_trials(trials(), mapping())
    seg = ds.params["segments"][1]
    part = ds.slice(seg["start"] + 3, seg["stop"] + 4)
    assert [(s["trial"], s["start"], s["stop"]) for s in part.params["segments"]] == [
        (seg["trial"], 0, seg["stop"] - seg["start"] - 3), (ds.params["segments"][2]["trial"], len(part) - 4, len(part))]
    assert "split_rows" not in part.params


def _folder(tmp_path: Path) -> tuple[Path, Path]:
    import pandas as pd

    folder = tmp_path / "recordings"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for k, name in enumerate(NAMES):
        n = 700
        t = 25.0 + np.arange(n) / 2000.0  # 2 kHz, a clock that starts mid-run
        x = np.cumsum(rng.normal(scale=1e-3, size=n))
        pd.DataFrame({"t": t, "xh": x, "vh": np.gradient(x) * 2000, "fh": rng.normal(size=n),
                      "xr": np.roll(x, 4), "fr": 0.5 * x + rng.normal(scale=0.01, size=n)}).to_csv(
            folder / f"{name}.csv", index=False)
    m = tmp_path / "map.toml"
    m.write_text("\n".join([
        'format = "lefo-mapping"', "version = 1", '[time]', 'column = "t"', 'unit = "s"',
        '[trials]', 'pattern = "*.csv"', "condition = '^(?P<condition>[a-z]+)'",
        '[split]', 'mode = "trials"', 'train = ["foam1", "free1", "rigid1"]', 'validation = ["foam2"]',
        'test = ["rigid2"]',
        '[human]', 'position_x = { column = "xh" }', 'velocity_x = { column = "vh" }', 'force_x = { column = "fh" }',
        'absent = ' + json.dumps([f for f in FEATURES if f not in ("position_x", "velocity_x", "force_x")]),
        '[robot]', 'position_x = { column = "xr" }', 'force_x = { column = "fr" }',
        'absent = ' + json.dumps([f for f in FEATURES if f not in ("position_x", "force_x")]), ""]))
    return folder, m


def test_train_and_evaluate_a_folder_of_trials(tmp_path, capsys):
    folder, m = _folder(tmp_path)
    ds = read_mapped(folder, m)
    assert ds.params["split"]["test"] == ["rigid2"] and len(ds) == 5 * 350
    out = tmp_path / "runs"
    assert main(["train", "--trace", str(folder), "--map", str(m), "--tiny", "--iterations", "1", "--window", "3",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(out), "--no-siblings", "--json", str(tmp_path / "s.json")]) == 0
    text = capsys.readouterr().out
    assert "human side: not scored and in no mean: position_y (absent)" in text
    assert "| rigid2 | position_x |" in text and "RMSE per condition" in text
    data = json.loads((tmp_path / "s.json").read_text())
    assert data["absent"]["human"] == [f for f in FEATURES if f not in ("position_x", "force_x")]
    assert data["scores"]["human"]["hold"]["rmse"]["mean"][1] is None
    assert set(data["groups"]["robot"]["lefo"]["condition"]) == {"rigid"}
    # --map on evaluate: a feature the mapping declares absent is left out as well
    m2 = tmp_path / "map2.toml"
    m2.write_text(m.read_text().replace('force_x = { column = "fr" }\nabsent = [', 'absent = ["force_x", '))
    assert main(["evaluate", str(out), "--no-siblings", "--map", str(m2), "--json", str(tmp_path / "s2.json")]) == 0
    data2 = json.loads((tmp_path / "s2.json").read_text())
    assert "force_x" in data2["absent"]["human"] and data2["scores"]["human"]["hold"]["rmse"]["mean"][6] is None
