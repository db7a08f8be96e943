"""Checkpoints: identical predictions after a round trip; every kind of damage is a clear error."""

import json

import numpy as np
import pytest

from lefo.errors import CheckpointError
from lefo.model.checkpoint import META, WEIGHTS, load_checkpoint, save_checkpoint
from lefo.model.train import TrainConfig, train_pair
from lefo.trace import Trace


@pytest.fixture(scope="module")
def pair():
    rng = np.random.default_rng(0)
    n = 600
    human = np.cumsum(rng.standard_normal((n, 9)), axis=0) * 0.01
    human[:, 6:] = 0.0  # constant force: the out_constant mask must survive the round trip
    robot = np.vstack([human[:1], human[:-1]])
    trace = Trace(np.arange(n) / 1000.0, human, robot, name="ckpt")
    cfg = TrainConfig(window=3, human_depth=2, robot_depth=1, width=8, max_iterations=2, eval_samples=200)
    return trace, train_pair(trace, cfg, seed=4)


@pytest.mark.parametrize("side", ["human", "robot"])
def test_round_trip_identical_predictions(pair, side, tmp_path):
    trace, res = pair
    pred = getattr(res, side)
    save_checkpoint(pred, tmp_path / side)
    assert sorted(p.name for p in (tmp_path / side).iterdir()) == [META, WEIGHTS]  # no temp files left
    back = load_checkpoint(tmp_path / side)
    np.testing.assert_array_equal(back.predict_series(trace), pred.predict_series(trace))
    assert back.spec == pred.spec and back.method == pred.method and back.seed == 4
    assert back.history["best_iteration"] == res.history["best_iteration"]
    np.testing.assert_array_equal(back.normaliser.out_constant, pred.normaliser.out_constant)
    meta = json.loads((tmp_path / side / META).read_text())
    assert meta["features"][0] == "position_x" and meta["config"]["window"] == 3


def _saved(pair, tmp_path):
    save_checkpoint(pair[1].robot, tmp_path / "r")
    return tmp_path / "r"


def test_truncated_weights(pair, tmp_path):
    folder = _saved(pair, tmp_path)
    data = (folder / WEIGHTS).read_bytes()
    (folder / WEIGHTS).write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        load_checkpoint(folder)


def test_corrupt_weights_with_matching_record(pair, tmp_path):
    import hashlib

    folder = _saved(pair, tmp_path)
    junk = b"\x00" * 64
    (folder / WEIGHTS).write_bytes(junk)
    meta = json.loads((folder / META).read_text())
    meta.update(weights_bytes=len(junk), weights_sha256=hashlib.sha256(junk).hexdigest())
    (folder / META).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="safetensors"):
        load_checkpoint(folder)


def test_truncated_json(pair, tmp_path):
    folder = _saved(pair, tmp_path)
    text = (folder / META).read_text()
    (folder / META).write_text(text[: len(text) // 3])
    with pytest.raises(CheckpointError, match="not valid JSON"):
        load_checkpoint(folder)


@pytest.mark.parametrize("field, value, message", [
    ("features", ["position_x", "position_y"], "feature layout differs"),
    ("format_version", 99, "format version 99"),
    ("format", "something-else", "not a lefo-checkpoint"),
])
def test_metadata_mismatch(pair, tmp_path, field, value, message):
    folder = _saved(pair, tmp_path)
    meta = json.loads((folder / META).read_text())
    meta[field] = value
    (folder / META).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(folder)


def test_shape_mismatch_names_the_tensor(pair, tmp_path):
    folder = _saved(pair, tmp_path)
    meta = json.loads((folder / META).read_text())
    meta["architecture"]["width"] = 9
    (folder / META).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=r"0\.weight: found \[8, 54\], expected \[9, 54\]"):
        load_checkpoint(folder)


def test_missing_folder(tmp_path):
    with pytest.raises(CheckpointError, match="not a lefo checkpoint folder"):
        load_checkpoint(tmp_path / "nothing")


def _rewrite(folder, tensors):
    """Save ``tensors`` as the weights and record their size and SHA-256 (a consistent, hostile file)."""
    import hashlib

    from safetensors.torch import save

    data = save(tensors)
    (folder / WEIGHTS).write_bytes(data)
    meta = json.loads((folder / META).read_text())
    meta["weights_bytes"], meta["weights_sha256"] = len(data), hashlib.sha256(data).hexdigest()
    (folder / META).write_text(json.dumps(meta))


@pytest.mark.parametrize("name,value", [("0.weight", float("nan")), ("norm.out_std", float("inf")),
                                        ("norm.in_mean", float("-inf"))])
def test_non_finite_weights_or_normaliser_are_refused(pair, tmp_path, name, value):
    from safetensors.torch import load

    folder = _saved(pair, tmp_path)
    tensors = load((folder / WEIGHTS).read_bytes())
    tensors[name] = tensors[name].clone()
    tensors[name].view(-1)[0] = value
    _rewrite(folder, tensors)
    with pytest.raises(CheckpointError, match=f"tensor '{name}' holds 1 NaN or infinite"):
        load_checkpoint(folder)


@pytest.mark.parametrize("field,value", [("depth", 10**7), ("width", 10**6), ("depth", 0), ("width", "100"),
                                         ("output_dim", 10**9)])
def test_architecture_beyond_the_limits_is_refused_before_building(pair, tmp_path, field, value):
    folder = _saved(pair, tmp_path)
    meta = json.loads((folder / META).read_text())
    meta["architecture"][field] = value
    (folder / META).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=f"{field} is {value!r}"):  # from the JSON, before building
        load_checkpoint(folder)


def test_a_huge_window_is_refused(pair, tmp_path):
    folder = _saved(pair, tmp_path)
    meta = json.loads((folder / META).read_text())
    meta["window"] = 10**8
    (folder / META).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="window is 100000000"):
        load_checkpoint(folder)
