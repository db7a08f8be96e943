"""The lean forward pass against PyTorch, the model's NumPy path, and a dense reference."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lefo.errors import CheckpointError, DataError
from lefo.model.checkpoint import save_checkpoint
from lefo.model.nets import build_network
from lefo.model.normalise import Normaliser
from lefo.model.predictor import LefoPredictor, forward_numpy
from lefo.realtime.lean import LeanModel, mlp_forward, pack_mlp
from lefo.trace import Trace
from lefo.windows import WindowSpec

torch.set_num_threads(1)


def smooth_trace(n: int = 1500, seed: int = 0) -> Trace:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    human = np.cumsum(np.cumsum(rng.normal(scale=1e-4, size=(n, 9)), axis=0), axis=0)
    robot = np.roll(human, 3, axis=0) * 0.9 + rng.normal(scale=1e-5, size=(n, 9))
    return Trace(t, human, robot, name="smooth")


def make_predictor(side: str, depth: int, target: str = "residual", seed: int = 0) -> LefoPredictor:
    torch.manual_seed(seed)
    spec = WindowSpec(side)
    train = smooth_trace(seed=seed).split()[0]
    norm = Normaliser.fit(spec.build(train.human, train.robot), spec, target=target)
    out = 9 if side == "human" else 18
    net = build_network(spec.input_dim, out, depth).eval()
    return LefoPredictor(spec, net, norm)


def random_windows(m: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    tr = smooth_trace(seed=seed)
    win = WindowSpec("human").build(tr.human, tr.robot)
    return win.human[:m], win.robot[:m]


def test_kernel_matches_dense_reference_with_zero_inputs():
    rng = np.random.default_rng(0)
    dims = [23, 17, 31, 5]
    weights = [rng.normal(size=(dims[i + 1], dims[i])).astype(np.float32) for i in range(3)]
    biases = [rng.normal(size=dims[i + 1]).astype(np.float32) for i in range(3)]
    params, d, off = pack_mlp(weights, biases)
    assert list(d) == dims and off[-1] == params.size
    work = np.zeros(2 * 31, dtype=np.float32)
    idx = np.zeros(31, dtype=np.int64)
    out = np.zeros(5, dtype=np.float32)
    for trial in range(20):
        x = rng.normal(size=23).astype(np.float32)
        x[rng.random(23) < 0.5] = 0.0  # zero inputs are skipped: must not change the result
        h = x.astype(np.float64)
        for k, (w, b) in enumerate(zip(weights, biases)):
            h = w.astype(np.float64) @ h + b
            if k < 2:
                h = np.maximum(h, 0.0)
        mlp_forward(params, d, off, x, work, idx, out)
        np.testing.assert_allclose(out, h, rtol=1e-5, atol=1e-5 * np.abs(h).max())


def test_pack_rejects_unchained_layers():
    with pytest.raises(DataError, match="do not chain"):
        pack_mlp([np.zeros((4, 3)), np.zeros((2, 5))], [np.zeros(4), np.zeros(2)])


@pytest.mark.parametrize("side,depth,target", [("human", 12, "residual"), ("robot", 8, "residual"),
                                               ("human", 3, "absolute"), ("robot", 2, "absolute")])
def test_lean_equals_pytorch_to_float32_precision(side, depth, target):
    p = make_predictor(side, depth, target)
    lean = LeanModel.from_predictor(p)
    assert lean.depth == depth
    hw, rw = random_windows(300)
    torch_pred = p.predict_batch(hw, rw)
    lean_pred = lean.predict_batch(hw, rw)
    numpy_pred = forward_numpy(p.export_arrays(), hw, rw)
    # compare the network's contribution (pred − ref): ref cancels in the residual form
    ref = rw[:, -1] if side == "human" else hw[:, -1]
    ref = ref if target == "residual" else 0.0
    scale = np.abs(torch_pred - ref).max()
    assert scale > 0
    assert np.abs(lean_pred - torch_pred).max() <= 1e-5 * scale
    assert np.abs(lean_pred - numpy_pred).max() <= 1e-5 * scale


def test_lean_from_real_checkpoint_and_export_round_trip(tmp_path):
    for side, depth in (("human", 12), ("robot", 8)):
        p = make_predictor(side, depth)
        save_checkpoint(p, tmp_path / side)
        lean = LeanModel.from_checkpoint(tmp_path / side)
        hw, rw = random_windows(100, seed=3)
        ref = p.predict_batch(hw, rw)
        delta = np.abs(ref - (rw[:, -1] if side == "human" else hw[:, -1])).max()
        assert np.abs(lean.predict_batch(hw, rw) - ref).max() <= 1e-5 * delta
        path = lean.save(tmp_path / f"{side}.safetensors")
        again = LeanModel.load(path)
        assert np.array_equal(again.predict_batch(hw, rw), lean.predict_batch(hw, rw))
        assert (again.side, again.window, again.residual) == (lean.side, lean.window, lean.residual)


def test_corrupt_lean_export_fails_clearly(tmp_path):
    lean = LeanModel.from_predictor(make_predictor("robot", 2))
    path = lean.save(tmp_path / "lean.safetensors")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="lean export"):
        LeanModel.load(path)
    path.write_bytes(b"not a safetensors file at all")
    with pytest.raises(CheckpointError):
        LeanModel.from_checkpoint(path)


def test_windows_of_the_wrong_shape_are_refused():
    lean = LeanModel.from_predictor(make_predictor("human", 2))
    with pytest.raises(DataError, match="shape"):
        lean.predict_batch(np.zeros((2, 9, 9)), np.zeros((2, 10, 9)))
    bad = np.zeros((1, 10, 9))
    bad[0, 3, 4] = np.nan
    with pytest.raises(DataError, match="non-finite"):
        lean.predict_batch(bad, np.zeros((1, 10, 9)))


def test_targets_constant_in_training_are_held_like_the_model_does():
    tr = smooth_trace(seed=4)
    robot = tr.robot.copy()
    robot[:, 8] = 0.0  # force z constant (free air)
    tr = Trace(tr.time, tr.human, robot, name="free-air")
    spec = WindowSpec("human")
    train = tr.split()[0]
    norm = Normaliser.fit(spec.build(train.human, train.robot), spec)
    assert norm.out_constant[8]
    torch.manual_seed(2)
    p = LefoPredictor(spec, build_network(spec.input_dim, 9, 2).eval(), norm)
    win = spec.build(tr.human, tr.robot)
    lean = LeanModel.from_predictor(p).predict_batch(win.human[:50], win.robot[:50])
    assert np.array_equal(lean[:, 8], p.predict_batch(win.human[:50], win.robot[:50])[:, 8])
    assert np.all(lean[:, 8] == norm.out_mean[8])


def test_a_lean_export_with_nan_weights_is_refused(tmp_path):
    from safetensors.numpy import load_file, save_file
    from safetensors import safe_open

    path = LeanModel.from_predictor(make_predictor("robot", 2)).save(tmp_path / "lean.safetensors")
    with safe_open(str(path), framework="numpy") as fh:
        meta = fh.metadata()
    tensors = load_file(str(path))
    tensors["params"][5] = np.nan
    save_file(tensors, str(path), metadata=meta)
    with pytest.raises(CheckpointError, match="weights hold 1 NaN or infinite"):
        LeanModel.load(path)


def test_teleop_refuses_a_checkpoint_with_nan_weights(tmp_path, capsys):
    import hashlib
    import json

    from safetensors.torch import load, save

    from lefo.cli import main
    from lefo.io import write_trace

    for side, depth in (("human", 2), ("robot", 2)):
        save_checkpoint(make_predictor(side, depth), tmp_path / "ck" / side)
    weights = tmp_path / "ck" / "robot" / "weights.safetensors"
    tensors = load(weights.read_bytes())
    tensors["0.weight"][0, 0] = float("nan")
    data = save(tensors)
    weights.write_bytes(data)
    meta_path = tmp_path / "ck" / "robot" / "checkpoint.json"
    meta = json.loads(meta_path.read_text())
    meta["weights_bytes"], meta["weights_sha256"] = len(data), hashlib.sha256(data).hexdigest()
    meta_path.write_text(json.dumps(meta))
    write_trace(smooth_trace(3000), tmp_path / "t.csv")
    code = main(["teleop", "--checkpoint", str(tmp_path / "ck"), "--trace", str(tmp_path / "t.csv"), "--duration", "0.5"])
    assert code == 2
    assert "NaN or infinite" in capsys.readouterr().err
