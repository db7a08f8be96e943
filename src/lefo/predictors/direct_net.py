"""LeFo's networks with direct multi-horizon heads (``lefo-direct``) and their MSE twin
(``mse-direct``): issue 11's learned burst concealer.

Follow one fit (:meth:`DirectNet.fit_parts`, on what a receiver held; ``fit`` on a trace):

1. ridge-direct (:class:`~lefo.predictors.direct.DirectRidge`) on the same parts: its per-horizon
   linear models are the skip path, its training envelope the envelope;
2. per training anchor j: the direct features of :mod:`lefo.conceal.k_direct` at the newest
   received row, the first D₀ of them (the ones that depend on j only; on the human side the
   own-motion block at the concealed row r stays with the skip) standardised as the MLP's input
   z; targets the increments ``true[j+h] − view[j]`` for h = 1 … H, standardised per horizon and
   feature; the skip's prediction of them as the fixed second input column;
3. one side of the game (:func:`lefo.model.game.run_game`, the training loop of
   :mod:`lefo.model.trainer`) with the heads' utilities (:mod:`lefo.model.heads`): the leader
   (human side, 12 × 100 ReLU) maximises MI, the follower (robot side, 8 × 100) minimises KL;
   ``method="mse"`` is the ablation; the validation part picks the step;
4. gating as ridge-direct's: hold outside the envelope, and the shrinkage toward hold per horizon
   and feature on the validation part (:mod:`lefo.predictors.gating`).

The paper's one-step networks (``lefo``, ``mse``; :mod:`lefo.model.predictor`) are unchanged: the
paper-literal preset. This module imports PyTorch; the registry builds it on demand.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import numpy as np
import torch

from ..conceal.k_direct import n_direct_features
from ..conceal.k_dnet import pack_dnet
from ..conceal.kernel import DIRECT_NET, ENVELOPE, ConcealKernel
from ..errors import ConfigError, DataError
from ..features import N_FEATURES
from ..model.config import TrainConfig
from ..model.game import METHODS, run_game
from ..model.heads import DirectHeads, heads_loss, residual_log_var
from ..model.nets import hidden_linears
from ..model.normalise import is_constant, safe_std
from ..model.trainer import SideTrainer
from ..trace import Trace
from ..windows import WindowSpec
from .base import Predictor
from .direct import DirectRidge, HorizonFeatures, features_at, horizon_groups
from .gating import shrinkage
from .receiver import ReceiverPart

__all__ = ["DirectNet", "DIRECT_CONFIG"]

logger = logging.getLogger(__name__)

#: The training of the direct heads: the paper's optimiser, sizes and schedule; fewer game
#: iterations and steps per epoch than the one-step networks (each step trains H heads at once),
#: KSG on 1000 validation windows per probe horizon: 300 SGD steps of batch 32, so that one side
#: trains in seconds (the 10-seed ablation of benchmarks/ablation_direct_net.py fits this machine).
DIRECT_CONFIG = TrainConfig(max_iterations=3, max_steps_per_epoch=100, eval_samples=1000)


class DirectNet(Predictor):
    """One side's network with direct heads for horizons 1 … H and a ridge-direct skip, gated to hold.

    Args:
        spec: the run's window spec (``window`` ≥ 3 samples of history).
        method: ``"lefo"`` (the game's utilities) or ``"mse"`` (the ablation).
        horizons: H; beyond H the H-th head is used.
        seed: seeds the network's initialisation and the minibatch order.
        config: a :class:`~lefo.model.config.TrainConfig` (or its JSON dict); its depths, width,
            optimiser and schedule are used (its window is the spec's). Default :data:`DIRECT_CONFIG`.
        stride, margin, own_delay: as :class:`~lefo.predictors.direct.DirectRidge`.
    """

    def __init__(self, spec: WindowSpec, method: str = "lefo", horizons: int = 64, seed: int = 0,
                 config: TrainConfig | dict[str, Any] | None = None, stride: int = 1, margin: float = 0.25,
                 own_delay: int = 1) -> None:
        super().__init__(spec)
        if method not in METHODS:
            raise ConfigError(f"direct network: method must be one of {METHODS}; got {method!r}")
        self.method = method
        self.name = f"{method}-direct"
        self.seed = int(seed)
        config = DIRECT_CONFIG if config is None else config
        self.config = config if isinstance(config, TrainConfig) else TrainConfig.from_json(dict(config))
        # the skip path; it validates horizons, stride, margin, own_delay and the window
        self.ridge = DirectRidge(spec, horizons=horizons, stride=stride, margin=margin, own_delay=own_delay)
        self.horizons = self.ridge.horizons

    @property
    def offsets(self) -> tuple[int, ...] | None:
        return self.ridge.offsets

    @property
    def d0(self) -> int:
        """D₀: the MLP's inputs, the direct features that depend on j and b = min(j, o) only."""
        return n_direct_features(self.spec.window, 0)

    # --- fitting ------------------------------------------------------------------------
    def fit(self, train: Trace, val: Trace | None = None) -> "DirectNet":
        if not isinstance(train, Trace) or not isinstance(val, Trace):
            raise DataError(f"{self.name}.fit needs the training and validation parts as lefo Traces "
                            "(the validation part picks the game's step and the shrinkage)")
        return self.fit_parts(ReceiverPart.from_trace(train, self.side), ReceiverPart.from_trace(val, self.side))

    def _rows(self, part: ReceiverPart, stride: int) -> dict[str, np.ndarray]:
        """Per anchor j: x₀ (m, D₀), skip (m, H, 9), targets (m, H, 9), inside the envelope (m, H)."""
        w, H, n = self.spec.window, self.horizons, len(part)
        if n < w + H + 2:
            raise DataError(f"fitting {self.name} with a window of {w} and {H} horizons needs at least "
                            f"{w + H + 2} rows per part; got {n}")
        j = part.anchors(w, H)[::stride]  # windows and horizons within one trial
        skip, y = np.empty((j.size, H, N_FEATURES)), np.empty((j.size, H, N_FEATURES))
        inside = np.empty((j.size, H), dtype=bool)
        x0 = None
        feats = HorizonFeatures.of_part(self.ridge, part, j)  # the ridge's features, built once where they can be
        for h in range(1, H + 1):
            x, y[:, h - 1] = feats.at(h)
            x0 = x[:, :self.d0] if x0 is None else x0
            skip[:, h - 1] = x @ self.ridge.weights_[h - 1] + self.ridge.bias_[h - 1]
            inside[:, h - 1] = self.ridge.envelope_.inside(x)
        return {"x0": x0, "skip": skip, "y": y, "inside": inside}

    def _tensors(self, rows: dict[str, np.ndarray]) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
        """([z | skip_n] (m, D₀ + n), y_n (m, n)) float32 and skip_n, in the normalised units."""
        m = rows["y"].shape[0]
        z = (rows["x0"] - self.in_mean_) / self.in_std_
        skip_n = ((rows["skip"] - self.out_mean_) / self.out_std_).reshape(m, -1)  # (m, H·9) h-major
        y_n = ((rows["y"] - self.out_mean_) / self.out_std_).reshape(m, -1)
        x = np.concatenate([z, skip_n], axis=1).astype(np.float32)
        return torch.from_numpy(x), torch.from_numpy(y_n.astype(np.float32)), skip_n

    def fit_parts(self, train: ReceiverPart, val: ReceiverPart, skip: DirectRidge | None = None) -> "DirectNet":
        """Fit on what a receiver had (:class:`~lefo.predictors.receiver.ReceiverPart`).

        ``skip``: a ridge-direct already fitted on these same parts with this spec, horizons,
        stride, margin and own_delay (several seeds or both methods share one; it is
        deterministic), else it is fitted here.
        """
        if skip is None:
            self.ridge.fit_parts(train, val)
        else:
            same = (skip.spec, skip.horizons, skip.stride, skip.margin, skip.own_delay) == \
                (self.spec, self.horizons, self.ridge.stride, self.ridge.margin, self.ridge.own_delay)
            if not same or not hasattr(skip, "weights_"):
                raise ConfigError(f"{self.name}: skip must be a fitted DirectRidge with this network's spec, "
                                  f"horizons ({self.horizons}), stride, margin and own_delay")
            self.ridge = skip
        tr, va = self._rows(train, self.ridge.stride), self._rows(val, 1)
        self.in_mean_ = tr["x0"].mean(axis=0)
        self.in_std_ = safe_std(tr["x0"], self.in_mean_)
        self.out_mean_ = tr["y"].mean(axis=0)  # (H, 9)
        self.out_std_ = safe_std(tr["y"], self.out_mean_)
        constant = is_constant(tr["y"], self.out_mean_)  # (H, 9): nothing to learn, scale 0
        self.out_scale_ = np.where(constant, 0.0, self.out_std_)
        x, y, skip_n = self._tensors(tr)
        xv, yv, _ = self._tensors(va)
        torch.manual_seed(self.seed)  # He init of the MLP
        config = dataclasses.replace(self.config, window=self.spec.window)
        lv0 = residual_log_var(y.numpy(), skip_n) if (self.method == "lefo" and self.side == "robot") else None
        net = DirectHeads(self.d0, self.horizons, config.depth(self.side), config.width, config.dropout, lv0)
        loss = heads_loss(self.side, self.method, self.horizons, config.measurement_std, config.fidelity,
                          config.mi_ridge, present=~constant.ravel())
        trainer = SideTrainer(self.side, net, loss, x, y, xv, yv, config, self.seed)
        self.history_ = run_game({self.side: trainer}, config, self.method)
        self.net_ = trainer.net.eval()
        self._fit_gate(va)
        logger.info("%s (%s side): best game iteration %s of %d, alpha mean %.2f (ridge-direct %.2f)", self.name,
                    self.side, self.history_["best_iteration"], len(self.history_["iteration"]), self.alpha_.mean(),
                    self.ridge.alpha_.mean())
        return self

    def _fit_gate(self, va: dict[str, np.ndarray]) -> None:
        """α (H, 9): the shrinkage toward hold of the gated network on the validation part."""
        delta = va["skip"] + self._mlp(va["x0"])  # (m, H, 9)
        pred = np.where(va["inside"][:, :, None], delta, 0.0)
        self.alpha_ = np.stack([shrinkage(pred[:, h], va["y"][:, h]) for h in range(self.horizons)])

    def _mlp(self, x0: np.ndarray) -> np.ndarray:
        """(m, H, 9) the MLP's part of the increments in physical units (PyTorch, float32)."""
        z = torch.from_numpy(((x0 - self.in_mean_) / self.in_std_).astype(np.float32))
        with torch.no_grad():
            out = self.net_.mlp(z)[:, :self.horizons * N_FEATURES].numpy().astype(np.float64)
        return out.reshape(-1, self.horizons, N_FEATURES) * self.out_scale_

    def _require_fitted(self) -> None:
        if not hasattr(self, "net_"):
            raise ConfigError(f"{self.name} ({self.side} side) is not fitted: call fit() or fit_parts() first")

    # --- predictions --------------------------------------------------------------------
    def predict_at(self, own: np.ndarray, rem: np.ndarray, j, o, r) -> np.ndarray:
        """(m, 9) concealments of rows r from real remote rows ≤ j and own rows ≤ o (the PyTorch
        path of the kernel; remote rows after j and own rows after o are never read)."""
        self._require_fitted()
        j, o, r = (np.atleast_1d(np.asarray(a, dtype=np.int64)) for a in (j, o, r))
        out = rem[j].astype(np.float64)
        for k, sel in horizon_groups(j, o, r, self.horizons, self.spec.window):
            x = features_at(own, rem, j[sel], o[sel], r[sel], self.spec.window, self.offsets, self.ridge.replica_)
            inside = self.ridge.envelope_.inside(x)
            delta = x @ self.ridge.weights_[k] + self.ridge.bias_[k] + self._mlp(x[:, :self.d0])[:, k]
            out[sel[inside]] += (self.alpha_[k] * delta)[inside]
            if not inside.all():  # outside the envelope: ridge-direct's own fallback (hold, or its replica's force)
                out_sel = sel[~inside]
                out[out_sel] = self.ridge.predict_at(own, rem, j[out_sel], o[out_sel], r[out_sel])
        return out

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """One step (horizon 1) from the one-step windows: both placed on a row axis with
        j = o = t − 1 and r = t (the human side's own row t is not used: own_delay = 1)."""
        w = self.spec.window
        want = ((self.spec.human_rows, N_FEATURES), (self.spec.robot_rows, N_FEATURES))
        if (human_win.shape[1:], robot_win.shape[1:]) != want:
            raise DataError(f"{self.name}: windows must have {self.spec.human_rows} / {self.spec.robot_rows} rows "
                            f"of {N_FEATURES}; got {human_win.shape}, {robot_win.shape}")
        m, span = human_win.shape[0], w + 2  # rows k ↔ t − w − 1 + k
        own, rem = np.zeros((m, span, N_FEATURES)), np.zeros((m, span, N_FEATURES))
        if self.side == "human":  # own: human rows t−w+1 … t−1 at k = 2 … w; remote: robot rows t−w … t−1
            own[:, 2:w + 1], rem[:, 1:w + 1] = human_win[:, :w - 1], robot_win
        else:  # own: robot rows t−w … t−1; remote: human rows t−w … t−1
            own[:, 1:w + 1], rem[:, 1:w + 1] = robot_win, human_win
        base = np.arange(m) * span
        j = base + w
        return self.predict_at(own.reshape(-1, N_FEATURES), rem.reshape(-1, N_FEATURES), j, j, j + 1)

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        """The compiled concealer (kind ``DIRECT_NET``, :mod:`lefo.conceal.k_dnet`)."""
        self._require_fitted()
        skip = self.ridge.kernel(lo, hi)  # the direct block; its α (k_direct's fp after bias) is the net's
        n = self.horizons * N_FEATURES
        fp_d = skip.fp.copy()
        fp_d[ENVELOPE + n:ENVELOPE + 2 * n] = self.alpha_.ravel()
        linears = hidden_linears(self.net_.mlp)
        weights = [layer.weight.detach().numpy() for layer in linears]
        biases = [layer.bias.detach().numpy() for layer in linears]
        weights[-1], biases[-1] = weights[-1][:n], biases[-1][:n]  # the mean heads (not the log-variance)
        scale = (self.alpha_ * self.out_scale_).ravel()  # the MLP's part, gated as the skip
        ip, fp, wp, st0, sw = pack_dnet(skip.ip, fp_d, skip.st0.size, self.in_mean_, self.in_std_, scale, weights,
                                        biases)
        return ConcealKernel(name=self.name, side=self.side, kind=DIRECT_NET, window=self.spec.window,
                             ip=ip, fp=fp, wp=wp, st0=st0, sw_size=sw)
