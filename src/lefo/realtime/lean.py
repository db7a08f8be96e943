"""The lean forward pass: one LeFo prediction without PyTorch, allocating nothing per call.

The weights are exported once (:meth:`lefo.model.predictor.LefoPredictor.export_arrays`)
and packed into one flat float32 buffer; a numba kernel then runs the whole prediction:
window gather → :func:`lefo.model.predictor.preprocess` (mirrored exactly, float64) → the
ReLU MLP (float32, like PyTorch) → :func:`~lefo.model.predictor.postprocess` (float64).

Why this kernel (measured by ``lefo bench``; candidates were NumPy with preallocated
buffers and a bias-augmented matrix, onnxruntime with one thread and I/O binding, and numba
kernels in several layouts):

* the first layer (dense input) as dot products, four rows at a time, over W₀ row-major
  (0.35 µs less than a sum of rows for the leader);
* the later layers' weights stored transposed, (in, out) row-major, so a layer is a sum of rows
  ``y += x_i · Wᵀ[i]`` — an axpy over contiguous memory that LLVM vectorises; with
  reassociation and fused multiply-adds allowed (:data:`SIMD_SUMS`, NaN kept) it runs 1.2 ×
  faster still;
* ReLU leaves about half of each hidden layer at exactly zero: the kernel first collects
  the non-zero inputs and skips the rows of the zero ones (exact: 0·w adds nothing), which
  halves both the multiply-adds and the weight bytes read;
* rows are added four at a time, ``((x0 r0 + x1 r1) + (x2 r2 + x3 r3))``, so the output
  vector is loaded and stored a quarter as often;
* one flat weight buffer with offsets: numba unboxes one array instead of a tuple of 26
  (a tuple costs about 2 µs per call to unbox).

The summation order differs from PyTorch's, so results agree to float32 rounding
(≈1e-6 relative), not bit for bit; tests check that against the real network.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numba as nb
import numpy as np

from .. import _files
from ..errors import CheckpointError, DataError
from ..features import FEATURES, N_FEATURES, SIDES

__all__ = ["LeanModel", "pack_mlp", "mlp_forward", "dot_layer", "SIMD_SUMS", "LEAN_FORMAT", "LEAN_FILE"]

log = logging.getLogger(__name__)

#: Version tag of the lean export file (``lean.safetensors``).
LEAN_FORMAT = "lefo-lean-2"  # 2: the first layer row-major (lefo-lean-1 files: re-export)
#: numba's fast-math flags for the float32 layer sums: reassociation (so a sum runs in SIMD
#: lanes), fused multiply-adds and no signed zeros, but NaN and infinity keep their IEEE meaning
#: (a NaN input still comes out NaN). Measured by ``lefo bench``: the human network's forward
#: pass 6.8 → 5.7 µs.
SIMD_SUMS = {"reassoc", "contract", "nsz"}
LEAN_FILE = "lean.safetensors"


def pack_mlp(weights: list[np.ndarray], biases: list[np.ndarray],
             outputs: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pack (out, in) weights and (out,) biases into (params float32, dims int64, offsets int64).

    Layer k occupies ``params[offsets[k] : offsets[k] + dims[k]·dims[k+1]]``, row-major: the first
    as W₀ (out, in) (dot products over the dense input), the others as Wₖᵀ (in, out) (sums of
    rows over the non-zero inputs); each followed by its ``dims[k+1]`` biases. ``outputs`` keeps only the first rows of
    the last layer (the follower's mean, without its log-variance).
    """
    if len(weights) != len(biases) or not weights:
        raise DataError(f"need as many weight matrices as bias vectors (≥ 1); got {len(weights)} and {len(biases)}")
    ws = [np.asarray(w, dtype=np.float32) for w in weights]
    bs = [np.asarray(b, dtype=np.float32) for b in biases]
    if outputs is not None:
        ws[-1], bs[-1] = ws[-1][:outputs], bs[-1][:outputs]
    dims = [ws[0].shape[1]]
    for k, (w, b) in enumerate(zip(ws, bs)):
        if w.ndim != 2 or w.shape[1] != dims[-1] or b.shape != (w.shape[0],):
            raise DataError(
                f"layer {k}: weight {w.shape} and bias {b.shape} do not chain from {dims[-1]} inputs "
                "(expected weight (out, in) with in = the previous layer's out, bias (out,))"
            )
        dims.append(w.shape[0])
    offsets = np.zeros(len(ws) + 1, dtype=np.int64)
    for k, w in enumerate(ws):
        offsets[k + 1] = offsets[k] + w.size + w.shape[0]
    params = np.empty(int(offsets[-1]), dtype=np.float32)
    for k, (w, b) in enumerate(zip(ws, bs)):
        o = int(offsets[k])
        params[o:o + w.size] = (w if k == 0 else w.T).ravel()  # W₀ (out, in); then Wᵀ (in, out), row-major
        params[o + w.size:o + w.size + b.size] = b
    return params, np.asarray(dims, dtype=np.int64), offsets


@nb.njit(cache=True, fastmath=SIMD_SUMS, boundscheck=False, nogil=True)
def dot_layer(params, din, dout, relu, x, y):  # pragma: no cover - compiled
    """y = W₀ x + b₀ (ReLU if relu, a NaN kept), W₀ row-major (dout × din) at params[0:] and b₀
    after it: dot products over a dense input, four outputs at a time (each input loaded once for
    four rows). The first layer of the lean network and of the direct nets (:mod:`lefo.conceal.k_dnet`)."""
    w = params[0:din * dout]
    b = params[din * dout:din * dout + dout]
    i = 0
    while i + 4 <= dout:
        a0 = b[i]
        a1 = b[i + 1]
        a2 = b[i + 2]
        a3 = b[i + 3]
        r0 = i * din  # row by row: written as one tuple the loop ran 3 × slower
        r1 = r0 + din
        r2 = r1 + din
        r3 = r2 + din
        for k in range(din):
            xk = x[k]
            a0 += w[r0 + k] * xk
            a1 += w[r1 + k] * xk
            a2 += w[r2 + k] * xk
            a3 += w[r3 + k] * xk
        y[i] = a0
        y[i + 1] = a1
        y[i + 2] = a2
        y[i + 3] = a3
        i += 4
    while i < dout:
        acc = b[i]
        row = i * din
        for k in range(din):
            acc += w[row + k] * x[k]
        y[i] = acc
        i += 1
    if relu:
        for j in range(dout):
            if y[j] < 0.0:  # a NaN stays NaN
                y[j] = 0.0


@nb.njit(cache=True, fastmath=SIMD_SUMS, boundscheck=False, nogil=True)
def mlp_forward(params, dims, offsets, x, work, idx, out):  # pragma: no cover - compiled
    """ReLU MLP on one float32 input ``x`` (dims[0],) into ``out`` (dims[-1],) float32.

    ``work`` is float32 scratch of at least 2·max(dims), ``idx`` int64 scratch of max(dims).
    h_{k+1} = relu(W_k h_k + b_k) for the hidden layers, y = W_L h_L + b_L (no ReLU).
    """
    n_layers = dims.shape[0] - 1
    width = work.shape[0] // 2
    cur = work[:width]
    nxt = work[width:]
    dot_layer(params, dims[0], dims[1], n_layers > 1, x, cur)
    for k in range(1, n_layers):
        din = dims[k]
        dout = dims[k + 1]
        o = offsets[k]
        bo = o + din * dout
        m = 0
        for i in range(din):  # the non-zero inputs (ReLU zeros add nothing)
            if cur[i] != 0.0:
                idx[m] = i
                m += 1
        for j in range(dout):
            nxt[j] = params[bo + j]
        q = 0
        while q + 4 <= m:  # y += x_a Wᵀ[a] + x_b Wᵀ[b] + x_c Wᵀ[c] + x_d Wᵀ[d]
            x0 = cur[idx[q]]
            x1 = cur[idx[q + 1]]
            x2 = cur[idx[q + 2]]
            x3 = cur[idx[q + 3]]
            s0 = o + idx[q] * dout
            s1 = o + idx[q + 1] * dout
            s2 = o + idx[q + 2] * dout
            s3 = o + idx[q + 3] * dout
            r0 = params[s0:s0 + dout]
            r1 = params[s1:s1 + dout]
            r2 = params[s2:s2 + dout]
            r3 = params[s3:s3 + dout]
            for j in range(dout):
                nxt[j] += (x0 * r0[j] + x1 * r1[j]) + (x2 * r2[j] + x3 * r3[j])
            q += 4
        while q < m:
            x0 = cur[idx[q]]
            s0 = o + idx[q] * dout
            r0 = params[s0:s0 + dout]
            for j in range(dout):
                nxt[j] += x0 * r0[j]
            q += 1
        if k < n_layers - 1:
            for j in range(dout):
                if nxt[j] < 0.0:
                    nxt[j] = 0.0
        cur, nxt = nxt, cur
    for j in range(dims[n_layers]):
        out[j] = cur[j]


@nb.njit(cache=True, fastmath=False, boundscheck=False, nogil=True)
def _predict_flat(xflat, ref, norm, residual, params, dims, offsets, work, idx, out):  # pragma: no cover
    """preprocess → MLP → postprocess for one flat float64 window ``xflat`` (D,) and ref (9,).

    Mirrors lefo.model.predictor.preprocess/postprocess operation for operation (float64):
    x = flat − tile(ref); z = (x − in_mean) / in_std → float32; pred = ref + y·out_scale + out_mean.
    ``norm`` packs in_mean (D), in_std (D), out_mean (9), out_scale (9); ``work`` is float32
    scratch laid out as [2 hidden buffers of max width | z (D) | y (9)].
    """
    d = dims[0]
    nf = ref.shape[0]
    width = (work.shape[0] - d - nf) // 2
    z = work[2 * width:2 * width + d]
    for i in range(d):
        x = xflat[i] - ref[i % nf] if residual else xflat[i] - 0.0
        z[i] = np.float32((x - norm[i]) / norm[d + i])
    y = work[2 * width + d:2 * width + d + nf]
    mlp_forward(params, dims, offsets, z, work[:2 * width], idx, y)
    for j in range(nf):
        base = ref[j] if residual else 0.0
        out[j] = (base + np.float64(y[j]) * norm[2 * d + nf + j]) + norm[2 * d + j]


@nb.njit(cache=True, fastmath=False, boundscheck=False, nogil=True)
def _predict_windows(human_win, robot_win, target_is_robot, residual, norm, params, dims, offsets,
                     xbuf, ref, work, idx, out):  # pragma: no cover
    """Predictions for a batch of windows (m, rows, 9) into ``out`` (m, 9)."""
    m, hr, nf = human_win.shape
    rr = robot_win.shape[1]
    for b in range(m):
        for r in range(hr):
            for f in range(nf):
                xbuf[r * nf + f] = human_win[b, r, f]
        for r in range(rr):
            for f in range(nf):
                xbuf[(hr + r) * nf + f] = robot_win[b, r, f]
        for f in range(nf):
            ref[f] = robot_win[b, rr - 1, f] if target_is_robot else human_win[b, hr - 1, f]
        _predict_flat(xbuf, ref, norm, residual, params, dims, offsets, work, idx, out[b])


@nb.njit(cache=True, fastmath=False, boundscheck=False, nogil=True)
def predict_ring(own, rem, row, cfg, norm, params, dims, offsets, xbuf, work, idx, out):  # pragma: no cover
    """One prediction of the remote side's row ``row`` from ring buffers (L, 9) of both sides.

    Ring slot of row j: j mod L. ``cfg`` = [window w, L, own side is human (0/1), the human
    rows' shift (1 when the leader sees its own next sample, else 0), residual (0/1)].
    Window of row j (lefo.windows.WindowSpec): human rows j−w+shift … j−1+shift, robot rows
    j−w … j−1; the reference is the remote (target) side's row j−1.
    """
    w = cfg[0]
    ring = cfg[1]
    own_is_human = cfg[2] == 1
    shift = cfg[3]
    nf = own.shape[1]
    for r in range(w):
        hs = (row - w + shift + r) % ring
        rs = (row - w + r) % ring
        for f in range(nf):
            if own_is_human:
                xbuf[r * nf + f] = own[hs, f]
                xbuf[(w + r) * nf + f] = rem[rs, f]
            else:
                xbuf[r * nf + f] = rem[hs, f]
                xbuf[(w + r) * nf + f] = own[rs, f]
    d = dims[0]
    ref = xbuf[d:d + nf]
    last = (row - 1) % ring
    for f in range(nf):
        ref[f] = rem[last, f]
    _predict_flat(xbuf, ref, norm, cfg[4] == 1, params, dims, offsets, work, idx, out)


@dataclass(frozen=True, eq=False)
class LeanModel:
    """One side's exported network and normalisation, run by the numba kernels.

    Build it with :meth:`from_arrays` (the dict of ``LefoPredictor.export_arrays()``),
    :meth:`from_predictor`, :meth:`from_checkpoint` or :meth:`load`.
    """

    side: str
    window: int
    leader_sees_next: bool
    residual: bool
    params: np.ndarray   # packed float32 weights (see pack_mlp)
    dims: np.ndarray     # int64 layer widths, input first
    offsets: np.ndarray  # int64 layer offsets into params
    norm: np.ndarray     # float64: in_mean (D), in_std (D), out_mean (9), out_scale (9)
    method: str = "lefo"

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise DataError(f"lean model side must be one of {SIDES}; got {self.side!r}")
        d = 2 * self.window * N_FEATURES
        if int(self.dims[0]) != d or int(self.dims[-1]) != N_FEATURES or self.norm.shape != (2 * d + 2 * N_FEATURES,):
            raise DataError(
                f"lean model of the {self.side} side: a window of {self.window} needs {d} inputs and "
                f"{N_FEATURES} outputs; the network has {int(self.dims[0])} → {int(self.dims[-1])} and "
                f"the normalisation {self.norm.shape[0]} values (the export does not match its window)"
            )
        for name, values in (("weights", self.params), ("normalisation", self.norm)):
            if not np.isfinite(values).all():
                raise DataError(f"lean model of the {self.side} side: its {name} hold "
                                f"{int((~np.isfinite(values)).sum())} NaN or infinite value(s); a network that is "
                                f"not finite cannot conceal (retrain: the training diverged)")

    # --- construction ------------------------------------------------------------------
    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Any]) -> "LeanModel":
        """From ``LefoPredictor.export_arrays()``: keeps only the mean outputs."""
        missing = [k for k in ("weights", "biases", "in_mean", "in_std", "out_mean", "out_std", "target",
                               "side", "window", "leader_sees_next") if k not in arrays]
        if missing:
            raise DataError(f"exported arrays lack {', '.join(missing)} (export with LefoPredictor.export_arrays())")
        if list(arrays.get("features", FEATURES)) != list(FEATURES):
            raise DataError(f"exported arrays have features {arrays['features']}; lefo uses {list(FEATURES)}")
        if arrays.get("activation", "relu") != "relu":
            raise DataError(f"the lean kernel runs ReLU networks; the export says {arrays['activation']!r}")
        mean_outputs = list(arrays.get("mean_outputs", range(N_FEATURES)))
        if mean_outputs != list(range(N_FEATURES)):
            raise DataError(f"the lean kernel expects the mean in outputs 0..8; the export says {mean_outputs}")
        params, dims, offsets = pack_mlp(list(arrays["weights"]), list(arrays["biases"]), outputs=N_FEATURES)
        # out_scale = out_std, except 0 for targets constant in training (the model's rule)
        scale = arrays.get("out_scale", arrays["out_std"])
        norm = np.concatenate([np.asarray(v, dtype=np.float64).ravel()
                               for v in (arrays["in_mean"], arrays["in_std"], arrays["out_mean"], scale)])
        return cls(side=str(arrays["side"]), window=int(arrays["window"]),
                   leader_sees_next=bool(arrays["leader_sees_next"]), residual=arrays["target"] == "residual",
                   params=params, dims=dims, offsets=offsets, norm=norm, method=str(arrays.get("method", "lefo")))

    @classmethod
    def from_predictor(cls, predictor: Any) -> "LeanModel":
        """From a trained :class:`~lefo.model.predictor.LefoPredictor` (needs PyTorch once)."""
        arrays = dict(predictor.export_arrays())
        arrays.setdefault("method", getattr(predictor, "method", "lefo"))
        return cls.from_arrays(arrays)

    @classmethod
    def from_checkpoint(cls, folder: str | os.PathLike) -> "LeanModel":
        """From a lean export (``lean.safetensors``) or a training checkpoint folder."""
        path = Path(folder)
        lean = path if path.is_file() else path / LEAN_FILE
        if lean.is_file():
            return cls.load(lean)
        from ..model.checkpoint import load_checkpoint  # PyTorch, once, at load time

        return cls.from_predictor(load_checkpoint(path))

    # --- running -----------------------------------------------------------------------
    @property
    def input_dim(self) -> int:
        return int(self.dims[0])

    @property
    def depth(self) -> int:
        """Number of hidden layers."""
        return int(self.dims.shape[0]) - 2

    @property
    def macs(self) -> int:
        """Multiply-adds of one dense forward pass (before skipping ReLU zeros)."""
        return int(np.sum(self.dims[:-1] * self.dims[1:]))

    def scratch(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fresh (xbuf float64, work float32, idx int64) buffers for the kernels."""
        width = int(self.dims.max())
        return (np.zeros(self.input_dim + N_FEATURES), np.zeros(2 * width + self.input_dim + N_FEATURES, dtype=np.float32),
                np.zeros(width, dtype=np.int64))

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """(m, 9) predictions from (m, window, 9) windows (the same maths as the streaming path)."""
        hw = np.ascontiguousarray(human_win, dtype=np.float64)
        rw = np.ascontiguousarray(robot_win, dtype=np.float64)
        shape = (self.window, N_FEATURES)
        if hw.ndim != 3 or rw.ndim != 3 or hw.shape[1:] != shape or rw.shape[1:] != shape or hw.shape[0] != rw.shape[0]:
            raise DataError(f"windows must both have shape (m, {self.window}, {N_FEATURES}); got {hw.shape} and {rw.shape}")
        if not (np.isfinite(hw).all() and np.isfinite(rw).all()):
            raise DataError("windows hold non-finite values; conceal or interpolate lost samples first")
        out = np.empty((hw.shape[0], N_FEATURES))
        xbuf, work, idx = self.scratch()
        _predict_windows(hw, rw, self.side == "human", self.residual, self.norm, self.params, self.dims,
                         self.offsets, xbuf[:self.input_dim], xbuf[self.input_dim:], work, idx, out)
        return out

    # --- lean export file (no pickle: safetensors + JSON metadata) ----------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write ``path`` (a folder gets ``lean.safetensors``) atomically; returns the file."""
        from safetensors.numpy import save

        path = Path(path)
        if path.is_dir():
            path = path / LEAN_FILE
        meta = {"format": LEAN_FORMAT, "side": self.side, "window": str(self.window),
                "leader_sees_next": json.dumps(self.leader_sees_next), "residual": json.dumps(self.residual),
                "method": self.method, "features": json.dumps(list(FEATURES))}
        blob = save({"params": self.params, "dims": self.dims, "offsets": self.offsets, "norm": self.norm}, metadata=meta)
        return _files.write_bytes(path, blob)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "LeanModel":
        """Read a file written by :meth:`save`; a corrupt or foreign file gives CheckpointError."""
        from safetensors import safe_open

        path = Path(path)
        try:
            with safe_open(str(path), framework="numpy") as fh:
                meta = fh.metadata() or {}
                tensors = {k: fh.get_tensor(k) for k in fh.keys()}
        except Exception as exc:  # safetensors raises several types on corrupt files
            raise CheckpointError(f"{path}: not a readable lean export ({exc}); re-export it from the checkpoint") from exc
        if meta.get("format") != LEAN_FORMAT:
            raise CheckpointError(f"{path}: format {meta.get('format')!r}, expected {LEAN_FORMAT!r}; re-export it")
        if json.loads(meta.get("features", "[]")) != list(FEATURES):
            raise CheckpointError(f"{path}: features {meta.get('features')} differ from lefo's {list(FEATURES)}")
        try:
            return cls(side=meta["side"], window=int(meta["window"]), leader_sees_next=json.loads(meta["leader_sees_next"]),
                       residual=json.loads(meta["residual"]), params=tensors["params"].astype(np.float32),
                       dims=tensors["dims"].astype(np.int64), offsets=tensors["offsets"].astype(np.int64),
                       norm=tensors["norm"].astype(np.float64), method=meta.get("method", "lefo"))
        except (KeyError, ValueError, DataError) as exc:
            raise CheckpointError(f"{path}: incomplete lean export ({exc}); re-export it from the checkpoint") from exc
