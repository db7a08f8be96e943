"""lefo-direct / mse-direct: the compiled kernel against the PyTorch forward, the heads, what a
receiver may not see, gating to hold, and the heads' utilities against the one-step ones."""

import dataclasses
import math

import numpy as np
import pytest
import torch

import lefo
from lefo import registry
from lefo.conceal.kernel import DIRECT_NET, RING, k_observe, k_predict
from lefo.errors import ConfigError
from lefo.model.game import heads_information, ksg_information, probe_horizons
from lefo.model.heads import DirectHeads, gaussian_mi_heads, heads_loss
from lefo.model.losses import gaussian_mi, side_loss
from lefo.model.trainer import SideTrainer
from lefo.predictors.direct import DirectRidge, features_at
from lefo.predictors.direct_net import DIRECT_CONFIG, DirectNet
from lefo.windows import WindowSpec

from _conceal_driver import bursts, hidden_perturbed, receive

H = 8
#: a few SGD steps: the tests check the forms, not the skill
QUICK = dataclasses.replace(DIRECT_CONFIG, max_iterations=2, max_steps_per_epoch=15, eval_samples=300)


@pytest.fixture(scope="module")
def parts():
    return lefo.simulate("tapping_max_stiffness_z", seed=0, duration=4.0).split()


@pytest.fixture(scope="module", params=[("human", "lefo"), ("robot", "lefo"), ("robot", "mse")], ids=str)
def fitted(request, parts):
    side, method = request.param
    train, val, _ = parts
    return DirectNet(WindowSpec(side, 20), method=method, horizons=H, seed=3, config=QUICK).fit(train, val)


def rings(test, side):
    own, rem = test.side(side).copy(), test.side("robot" if side == "human" else "human").copy()
    own_r, rem_r = np.zeros((RING, 9)), np.zeros((RING, 9))
    own_r[:], rem_r[:] = own[:RING], rem[:RING]
    return own, rem, own_r, rem_r


def test_kernel_equals_the_pytorch_forward(fitted, parts):
    own, rem, own_r, rem_r = rings(parts[2], fitted.side)
    kern = fitted.kernel()
    assert kern.kind == DIRECT_NET and kern.wp.dtype == np.float32
    st, sw, si = kern.buffers()
    out = np.zeros(9)
    rng = np.random.default_rng(1)
    net_moved = 0
    for _ in range(12):
        j = int(rng.integers(25, RING - 3 * H))
        k_observe(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own_r, rem_r, j, j)
        for r in range(j + 1, j + 2 * H):  # a burst: the MLP once, then the cache; beyond H too
            o = r - 1 if fitted.side == "human" else j
            k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own_r, rem_r, j, o, r, out)
            ref = fitted.predict_at(own, rem, j, o, r)[0]
            scale = np.abs(ref - rem[j]) + 1e-9 * (1 + np.abs(rem[j]))
            np.testing.assert_array_less(np.abs(out - ref), 1e-4 * scale + 1e-12)
            k = min(r - j, H) - 1  # the skip alone, with the same gate: the MLP's part is the rest
            x = features_at(own, rem, [j], [o], [r], 20, fitted.offsets, fitted.ridge.replica_)
            skip = rem[j] + fitted.alpha_[k] * (x @ fitted.ridge.weights_[k] + fitted.ridge.bias_[k])[0]
            net_moved += np.abs(out - skip).max() > 1e-6 * np.abs(ref - rem[j]).max()
        for o in (j - 2, j - 1, j - 2):  # own rows behind j (a replay boundary): b = o, the cache follows b
            k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own_r, rem_r, j, o, j + 3, out)
            ref = fitted.predict_at(own, rem, j, o, j + 3)[0]
            np.testing.assert_array_less(np.abs(out - ref), 1e-4 * (np.abs(ref - rem[j]) + 1e-9 * (1 + np.abs(rem[j]))) + 1e-12)
    assert net_moved > 20  # the network part contributes, not only the skip


def test_predict_batch_is_the_first_horizon(fitted, parts):
    test = parts[2]
    win = fitted.spec.build(test.human, test.robot)
    got = fitted.predict_batch(win.human[:300], win.robot[:300])
    t = win.index[:300]
    own, rem = test.side(fitted.side), test.side(fitted.spec.target_side)
    ok = t - 1 >= fitted.spec.window
    ref = fitted.predict_at(own, rem, t[ok] - 1, t[ok] - 1, t[ok])
    np.testing.assert_allclose(got[ok], ref, rtol=1e-6, atol=1e-12)


def test_rows_beyond_j_and_o_do_not_move_the_output(fitted, parts):
    test = parts[2]
    own, rem = test.side(fitted.side), test.side(fitted.spec.target_side)
    lost = bursts(len(test), 13, 70)
    kern = fitted.kernel()
    base = receive(kern, own, rem, lost)
    own2, rem2 = hidden_perturbed(own, rem, lost, fitted.side == "human", np.random.default_rng(0))
    np.testing.assert_array_equal(receive(kern, own2, rem2, lost)[lost], base[lost])
    last = np.maximum.accumulate(np.where(~lost, np.arange(len(lost)), 0))
    assert not np.allclose(base[lost], rem[last][lost])  # it conceals, it does not only hold
    # the PyTorch path: remote rows after j and own rows after o are never read
    j, r = 400, 406
    o = r - 1 if fitted.side == "human" else j
    own3, rem3 = own.copy(), rem.copy()
    rem3[j + 1:] += 5.0
    own3[o + 1:] += 5.0
    np.testing.assert_array_equal(fitted.predict_at(own3, rem3, j, o, r), fitted.predict_at(own, rem, j, o, r))


def test_outside_the_training_envelope_is_hold(fitted, parts):
    own, rem, own_r, rem_r = rings(parts[2], fitted.side)
    j, r = 300, 305
    o = r - 1 if fitted.side == "human" else j
    kern = fitted.kernel()
    st, sw, si = kern.buffers()
    out = np.zeros(9)
    k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own_r, rem_r, j, o, r, out)
    assert not np.allclose(out, rem[j])
    rem[j - 5] += 10.0  # far outside anything seen in training
    rem_r[j - 5] += 10.0
    k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own_r, rem_r, j, o, r, out)
    np.testing.assert_array_equal(out[:6], rem[j][:6])  # position and velocity: hold
    fallback = fitted.ridge.predict_at(own, rem, j, o, r)[0]  # force: hold, or ridge-direct's replica (robot side)
    np.testing.assert_allclose(out, fallback, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(fitted.predict_at(own, rem, j, o, r)[0], fallback, rtol=1e-12, atol=1e-15)
    if fitted.side == "human":
        np.testing.assert_array_equal(out, rem[j])


def test_never_worse_than_hold_on_validation(fitted, parts):
    val = parts[1]
    own, rem = val.side(fitted.side), val.side(fitted.spec.target_side)
    j = np.arange(20, len(val) - H)
    for h in range(1, H + 1):
        o = fitted.ridge.own_bound(j, j + h)  # the rule it was fitted and gated with
        pred = fitted.predict_at(own, rem, j, o, j + h)
        err = ((pred - rem[j + h]) ** 2).sum(0)
        hold = ((rem[j] - rem[j + h]) ** 2).sum(0)
        assert np.all(err <= hold * (1 + 1e-9) + 1e-30), (h, err / np.maximum(hold, 1e-300))
    assert fitted.alpha_.max() > 0.5


def test_heads_learn_distinct_horizons():
    """Targets y_h = h · tanh(z₀) (a different scale per horizon, nothing for the skip): the
    trained heads must recover the ratio between horizons."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    heads, m = 4, 2048
    z = rng.normal(size=(m, 3)).astype(np.float32)
    base = np.tanh(z[:, :1])
    y = np.concatenate([np.repeat(h * base, 9, axis=1) for h in range(1, heads + 1)], axis=1).astype(np.float32) / heads
    x = torch.from_numpy(np.concatenate([z, np.zeros((m, heads * 9), np.float32)], axis=1))
    net = DirectHeads(3, heads, depth=2, width=32)
    config = dataclasses.replace(QUICK, lr=0.05)
    trainer = SideTrainer("robot", net, heads_loss("robot", "mse", heads), x, torch.from_numpy(y), None, None, config, 0)
    trainer.run_epochs(6)
    out = trainer.outputs(x).numpy().reshape(m, heads, 9)[:, :, 0]
    slope = [np.polyfit(base[:, 0], out[:, h], 1)[0] for h in range(heads)]
    np.testing.assert_allclose(np.array(slope) / slope[0], np.arange(1, heads + 1), rtol=0.1)
    assert DirectHeads(3, heads, 2, 8)(x).abs().max() == 0  # untrained: exactly the (zero) skip


def test_heads_utilities_reduce_to_the_one_step_ones_at_one_horizon():
    g = torch.Generator().manual_seed(0)
    y = torch.randn(64, 9, generator=g)
    for side in ("human", "robot"):
        out = torch.randn(64, 18 if side == "robot" else 9, generator=g)
        for method in ("lefo", "mse"):
            o = out if method == "lefo" else out[:, :9]
            a = heads_loss(side, method, 1)(o, y)
            b = side_loss(side, method)(o, y)
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    s, s_hat = torch.randn(256, 3, 2, generator=g, dtype=torch.float64), torch.randn(256, 3, 2, generator=g, dtype=torch.float64)
    s_hat = s_hat + 2 * s
    batched = gaussian_mi_heads(s, s_hat)
    for h in range(3):
        torch.testing.assert_close(batched[h], gaussian_mi(s[:, h], s_hat[:, h]))
    rho = 0.8  # closed form of a bivariate Gaussian: I = −½ ln(1 − ρ²)
    a = torch.randn(200_000, 1, 1, generator=g, dtype=torch.float64)
    b = rho * a + math.sqrt(1 - rho ** 2) * torch.randn(200_000, 1, 1, generator=g, dtype=torch.float64)
    assert abs(float(gaussian_mi_heads(a, b, ridge=1e-9)[0]) + 0.5 * math.log(1 - rho ** 2)) < 0.01


def test_game_measures_probe_horizons():
    assert probe_horizons(1) == (1,) and probe_horizons(64) == (1, 5, 20, 64) and probe_horizons(8) == (1, 5, 8)
    rng = np.random.default_rng(0)
    s = rng.normal(size=(400, 9))
    s_hat = s + rng.normal(size=(400, 9))
    assert heads_information(s, s_hat) == ksg_information(s, s_hat)["total"]
    two = np.concatenate([s, s], axis=1), np.concatenate([s_hat, s], axis=1)  # h = 2 is perfect
    assert heads_information(*two) > heads_information(s, s_hat)


def test_registered_out_of_the_default_sweep_and_validated(parts):
    assert {"lefo-direct", "mse-direct"} <= set(registry.concealer_names("human"))
    assert "lefo-direct" not in registry.default_names() and "ridge-direct" in registry.default_names()
    pred = registry.build("mse-direct", "robot")
    assert isinstance(pred, DirectNet) and pred.spec.window == 20 and pred.method == "mse"
    with pytest.raises(ConfigError, match="method must be one of"):
        DirectNet(WindowSpec("human", 20), method="kl")
    with pytest.raises(ConfigError, match="horizons"):
        DirectNet(WindowSpec("human", 20), horizons=0)
    with pytest.raises(ConfigError, match="not fitted"):
        pred.kernel()
    train, val, _ = parts
    from lefo.predictors.receiver import ReceiverPart
    tr, va = ReceiverPart.from_trace(train, "robot"), ReceiverPart.from_trace(val, "robot")
    with pytest.raises(ConfigError, match="skip must be a fitted DirectRidge"):
        DirectNet(WindowSpec("robot", 20), horizons=H, config=QUICK).fit_parts(tr, va, skip=DirectRidge(WindowSpec("robot", 20), horizons=4))


@pytest.mark.parametrize("side", ["human", "robot"])
def test_the_training_rows_are_the_ridges_features_at_every_horizon(parts, side):
    """The training rows read the ridge's features through HorizonFeatures (built once where they
    can be); they must be what features_at gives horizon by horizon, bit for bit."""
    from lefo.predictors.receiver import ReceiverPart

    train, val, _ = parts
    net = DirectNet(WindowSpec(side, 20), horizons=H, config=QUICK)
    tr, va = ReceiverPart.from_trace(train, side), ReceiverPart.from_trace(val, side)
    net.ridge.fit_parts(tr, va)
    rows = net._rows(tr, 1)
    j = tr.anchors(20, H)
    for h in range(1, H + 1):
        r = j + h
        x = features_at(tr.own, tr.view, j, net.ridge.own_bound(j, r), r, 20, net.offsets, net.ridge.replica_)
        np.testing.assert_array_equal(rows["skip"][:, h - 1], x @ net.ridge.weights_[h - 1] + net.ridge.bias_[h - 1])
        np.testing.assert_array_equal(rows["y"][:, h - 1], tr.true[r] - tr.view[j])
        np.testing.assert_array_equal(rows["inside"][:, h - 1], net.ridge.envelope_.inside(x))
    np.testing.assert_array_equal(rows["x0"], x[:, :net.d0])
