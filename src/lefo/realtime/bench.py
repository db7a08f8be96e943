"""Per-prediction latency of both networks, batch 1, one thread: the lean paths, the
candidates that lost, and PyTorch eager, measured in the same run.

Paths timed per side (each call timed alone with ``perf_counter_ns``; median and p99):

* ``stream tick``: the full :class:`StreamingPredictor` row with a missing remote sample
  (``push_own`` + ``push_remote(None)`` + ``commit``: ring write, window gather,
  normalisation, network, de-normalisation) — what a 1 kHz loop pays to conceal. Each timed
  row is the first missing one after a received (untimed) row, so the network runs on every
  one: the rows of a longer run reuse the kernel's rolled rows, and beyond the stream's reach
  it holds, which costs nothing (an earlier version of this bench timed a stream that never
  received anything, and so mostly timed holds);
* ``prepared commit``: the same row when the endpoint prepared the concealment before the
  deadline (``push_own`` + ``prepare`` untimed; ``push_remote(None)`` + ``commit`` timed), also
  after a received row:
  what the 1 kHz loop pays on its critical path;
* ``lean predict``: :func:`~lefo.realtime.lean.predict_ring` (gather + pre/post + network);
* ``lean forward``: the bare network kernel :func:`~lefo.realtime.lean.mlp_forward`;
* ``numpy``: preallocated buffers, bias folded into an augmented matrix (one ``np.dot`` and
  one in-place ReLU per layer);
* ``onnxruntime``: the same network as an ONNX graph (Gemm + Relu), one intra-op thread,
  inputs and outputs bound once (I/O binding);
* ``torch eager``: the ``nn.Sequential`` in eval mode under ``no_grad`` (the reference).

Datagram cost (``packets``): one :func:`~lefo.realtime.packet.encode_into` +
:func:`~lefo.realtime.packet.decode_into` round trip (what a sender and a receiver pay per
datagram, without the socket), untagged (CRC only) and with the session's HMAC-SHA-256 tag,
timed in the same run; ``ratio`` is tagged / untagged.

Floors: ``call floor`` is an empty numba call taking the same arguments as ``lean forward``
(the Python → compiled dispatch cost); ``flop floor`` is the network's dense multiply-adds
at the machine's measured single-thread float32 GEMM rate (the time if every cycle did
useful arithmetic at BLAS efficiency). The lean kernel skips ReLU zeros, so it can beat the
dense flop floor.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Callable

import numba as nb
import numpy as np

from .. import _files
from .._optional import require, require_extra
from ..features import N_FEATURES
from . import packet as pk
from .lean import LeanModel, mlp_forward, predict_ring

__all__ = ["BenchRow", "BenchResult", "run_bench", "time_calls", "packet_costs"]

log = logging.getLogger(__name__)

BENCH_PURPOSE = "lefo bench (its onnxruntime row)"


def time_calls(fn: Callable[[], Any], repeats: int, warmup: int = 200) -> np.ndarray:
    """Nanoseconds of ``repeats`` separate calls of ``fn`` (after ``warmup`` untimed calls)."""
    for _ in range(warmup):
        fn()
    out = np.empty(repeats, dtype=np.int64)
    clock = time.perf_counter_ns
    for i in range(repeats):
        t0 = clock()
        fn()
        out[i] = clock() - t0
    return out


@nb.njit(cache=True)
def _empty(params, dims, offsets, x, work, idx, out):  # pragma: no cover - compiled
    return 0


@dataclass(frozen=True)
class BenchRow:
    side: str
    path: str
    median_us: float
    p99_us: float
    ratio_vs_torch: float  # torch eager median / this median (higher is faster)
    max_abs_diff: float    # vs torch eager on the same input (nan: not a prediction)


@dataclass(frozen=True)
class BenchResult:
    rows: list[BenchRow]
    source: str                 # "checkpoint DIR" or "freshly initialised default-size networks"
    floors: dict[str, dict[str, float]]  # side → call_floor_us, flop_floor_us, dense_macs, kernel_gflops
    gemm_gflops: float
    repeats: int
    packets: dict[str, Any]     # datagram encode + decode: crc_only / hmac_sha256 (median_us, p99_us), ratio

    def to_json(self) -> dict[str, Any]:
        """Strict-JSON data (a non-finite value, e.g. max_abs_diff of a path without a prediction, is null)."""
        return _files.jsonable({"source": self.source, "repeats": self.repeats, "gemm_gflops_1thread": self.gemm_gflops,
                                "floors": self.floors, "rows": [r.__dict__ for r in self.rows],
                                "packets": self.packets})

    def to_text(self) -> str:
        lines = [f"lefo bench: batch 1, one thread, {self.repeats} calls per path; networks: {self.source}",
                 f"single-thread float32 GEMM: {self.gemm_gflops:.1f} GFLOP/s", "",
                 f"{'side':6} {'path':15} {'median µs':>10} {'p99 µs':>9} {'× torch':>8} {'max |Δ|':>9}"]
        for r in self.rows:
            diff = "" if np.isnan(r.max_abs_diff) else f"{r.max_abs_diff:.1e}"
            lines.append(f"{r.side:6} {r.path:15} {r.median_us:10.2f} {r.p99_us:9.2f} {r.ratio_vs_torch:8.1f} {diff:>9}")
        lines.append("")
        for side, f in self.floors.items():
            lines.append(f"{side}: {f['dense_macs'] / 1e3:.0f} k dense MACs; call floor {f['call_floor_us']:.2f} µs, "
                         f"flop floor {f['flop_floor_us']:.2f} µs; lean forward runs at {f['kernel_gflops']:.1f} "
                         f"dense-equivalent GFLOP/s ({f['forward_over_floor']:.1f}× the flop floor + call floor)")
        c, h = self.packets["crc_only"], self.packets["hmac_sha256"]
        lines.append(f"datagram encode + decode: CRC only {c['median_us']:.2f} µs (p99 {c['p99_us']:.2f}), "
                     f"HMAC-SHA-256 tagged {h['median_us']:.2f} µs (p99 {h['p99_us']:.2f}): "
                     f"{self.packets['ratio']:.2f}× the untagged cost")
        return "\n".join(lines)


def packet_costs(repeats: int, seed: int = 0) -> dict[str, Any]:
    """Median / p99 µs of one datagram's encode + decode, untagged and tagged (same run)."""
    key = np.random.default_rng(seed).bytes(pk.KEY_SIZE)
    features = np.linspace(-1.0, 1.0, N_FEATURES)
    buf, out = bytearray(pk.PACKET_SIZE), np.zeros(N_FEATURES)
    state = {"c": 0}

    def round_trip(k: bytes | None) -> Callable[[], Any]:
        def call() -> Any:
            state["c"] += 1
            pk.encode_into(buf, "human", state["c"], state["c"], features, session=7, counter=state["c"], key=k)
            status = pk.decode_into(buf, pk.PACKET_SIZE, "human", out, session=7, key=k)[0]
            assert status == pk.OK
        return call

    result: dict[str, Any] = {}
    for name, k in (("crc_only", None), ("hmac_sha256", key)):
        ns = time_calls(round_trip(k), repeats)
        result[name] = {"median_us": float(np.median(ns)) / 1e3, "p99_us": float(np.percentile(ns, 99)) / 1e3}
    result["ratio"] = result["hmac_sha256"]["median_us"] / result["crc_only"]["median_us"]
    return result


def _gemm_gflops(size: int = 512, repeats: int = 5) -> float:
    """Single-thread float32 GEMM rate (BLAS), GFLOP/s: the practical arithmetic ceiling."""
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng(0)
    a = rng.standard_normal((size, size), dtype=np.float32)
    b = rng.standard_normal((size, size), dtype=np.float32)
    c = np.empty_like(a)
    with threadpool_limits(1):
        np.dot(a, b, out=c)
        best = min(time_calls(lambda: np.dot(a, b, out=c), repeats, warmup=1))
    return 2.0 * size**3 / best


def _numpy_path(weights: list[np.ndarray], biases: list[np.ndarray]) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[], Any]]:
    """Preallocated NumPy forward with bias folded into [W | b] · [x; 1]."""
    aug = [np.ascontiguousarray(np.hstack([w, b[:, None]])) for w, b in zip(weights, biases)]
    bufs = [np.ones(weights[0].shape[1] + 1, dtype=np.float32)] + [np.ones(w.shape[0] + 1, dtype=np.float32) for w in weights]
    last = len(aug) - 1

    def run() -> np.ndarray:
        for k, a in enumerate(aug):
            o = bufs[k + 1][:-1]
            np.dot(a, bufs[k], out=o)
            if k < last:
                np.maximum(o, 0.0, out=o)
        return bufs[-1][:-1]

    def load(x: np.ndarray) -> np.ndarray:
        bufs[0][:-1] = x
        return run()

    return load, run


def _onnx_path(weights: list[np.ndarray], biases: list[np.ndarray], x: np.ndarray) -> tuple[Callable[[], Any], np.ndarray]:
    """onnxruntime session on a Gemm/Relu graph, one thread, I/O bound once."""
    # onnx/onnxruntime are the optional extra lefo[bench]: imported only for this row
    ort = require("onnxruntime", BENCH_PURPOSE)
    onnx = require("onnx", BENCH_PURPOSE)
    TensorProto, helper, numpy_helper = onnx.TensorProto, onnx.helper, onnx.numpy_helper

    nodes, inits, prev = [], [], "x"
    for k, (w, b) in enumerate(zip(weights, biases)):
        inits += [numpy_helper.from_array(np.ascontiguousarray(w), f"W{k}"), numpy_helper.from_array(b[None, :], f"b{k}")]
        nodes.append(helper.make_node("Gemm", [prev, f"W{k}", f"b{k}"], [f"h{k}"], transB=1))
        prev = f"h{k}"
        if k < len(weights) - 1:
            nodes.append(helper.make_node("Relu", [prev], [f"r{k}"]))
            prev = f"r{k}"
    graph = helper.make_graph(nodes, "mlp", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, x.size])],
                              [helper.make_tensor_value_info(prev, TensorProto.FLOAT, [1, weights[-1].shape[0]])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    sess = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])
    xin = np.ascontiguousarray(x[None, :], dtype=np.float32)
    out = np.zeros((1, weights[-1].shape[0]), dtype=np.float32)
    binding = sess.io_binding()
    binding.bind_cpu_input("x", xin)
    binding.bind_output(prev, "cpu", 0, np.float32, list(out.shape), out.ctypes.data)
    return (lambda: sess.run_with_iobinding(binding)), out


def _networks(checkpoint: str | None, seed: int) -> tuple[dict[str, Any], str]:
    """side → (torch nn.Sequential, LeanModel); from a checkpoint or freshly initialised."""
    import torch

    from ..model.nets import DEFAULT_DEPTH, build_network
    from ..model.normalise import Normaliser
    from ..model.predictor import LefoPredictor
    from ..windows import WindowSpec

    nets: dict[str, Any] = {}
    if checkpoint:
        from ..model.checkpoint import load_checkpoint
        from .methods import side_folders

        for side, folder in side_folders(checkpoint).items():
            p = load_checkpoint(folder)
            nets[side] = (p.network.eval(), LeanModel.from_predictor(p), p)
        return nets, f"checkpoint {checkpoint}"
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    for side in ("human", "robot"):
        spec = WindowSpec(side)
        out_dim = N_FEATURES if side == "human" else 2 * N_FEATURES  # the follower also predicts a log-variance
        net = build_network(spec.input_dim, out_dim, DEFAULT_DEPTH[side]).eval()
        d = spec.input_dim
        norm = Normaliser(rng.normal(size=d) * 0.01, np.ones(d), np.zeros(N_FEATURES), np.ones(N_FEATURES))
        p = LefoPredictor(spec, net, norm)
        nets[side] = (net, LeanModel.from_predictor(p), p)
    return nets, "freshly initialised default-size networks (human 12 × 100, robot 8 × 100, He init)"


def run_bench(checkpoint: str | None = None, repeats: int = 20000, seed: int = 0) -> BenchResult:
    """Time every path for both sides (see the module docstring)."""
    require_extra("bench", BENCH_PURPOSE)  # fail before minutes of timing, not in the middle
    import torch

    torch.set_num_threads(1)
    nets, source = _networks(checkpoint, seed)
    gflops = _gemm_gflops()
    rows: list[BenchRow] = []
    floors: dict[str, dict[str, float]] = {}
    rng = np.random.default_rng(seed)
    for side, (net, lean, predictor) in nets.items():
        side_rows, floors[side] = _bench_side(side, net, lean, predictor, repeats, rng, gflops)
        rows += side_rows
    return BenchResult(rows=rows, source=source, floors=floors, gemm_gflops=gflops, repeats=repeats,
                       packets=packet_costs(repeats, seed))


def _streaming_paths(lean: Any, side: str, hist: np.ndarray, w: int, repeats: int) -> tuple[Any, Any]:
    """(the unprepared streaming rows with a missing packet, the prepared commits), each a function
    that returns the nanoseconds of ``repeats`` timed rows.

    Every timed row follows one untimed received row, so each is the first concealed row after a
    real one and runs the network: in a longer run the kernel would reuse its rolled rows, and
    beyond the stream's reach it holds without computing anything."""
    from .streaming import StreamingPredictor

    sp = StreamingPredictor.from_lean(lean)
    own_rows = hist[:, 0] if side == "human" else hist[:, 1]
    rem_rows = hist[:, 1] if side == "human" else hist[:, 0]
    for i in range(2 * w):
        sp.step(own_rows[i], rem_rows[i])
    state = {"i": 2 * w}
    clock = time.perf_counter_ns

    def rows(prepared: bool) -> np.ndarray:
        out = np.empty(repeats, dtype=np.int64)
        for k in range(repeats + 200):  # the first 200 untimed (warm-up)
            i = state["i"] % own_rows.shape[0]
            state["i"] += 2
            sp.step(own_rows[i], rem_rows[i])  # a received row
            nxt = (i + 1) % own_rows.shape[0]
            if prepared:
                sp.push_own(own_rows[nxt])
                sp.prepare()
                t0 = clock()
            else:
                t0 = clock()
                sp.push_own(own_rows[nxt])
            sp.push_remote(None)
            sp.commit()
            if k >= 200:
                out[k - 200] = clock() - t0
        return out

    return (lambda: rows(False)), (lambda: rows(True))


def _bench_side(side: str, net: Any, lean: Any, predictor: Any, repeats: int, rng: np.random.Generator,
                gflops: float) -> tuple[list[BenchRow], dict[str, float]]:
    """Every path of one side's network, timed; the rows and the floors of the lean kernel."""
    import torch

    from ..model.predictor import preprocess

    rows: list[BenchRow] = []
    w = lean.window
    hist = np.cumsum(rng.normal(scale=1e-3, size=(4 * w, 2, N_FEATURES)), axis=0)
    hw, rw = hist[-w:, 0][None], hist[-w:, 1][None]  # (1, w, 9) windows for the bare-network input
    z, _ = preprocess(hw, rw, predictor.spec, predictor.normaliser)
    z1 = np.ascontiguousarray(z[0])
    xt = torch.from_numpy(z.copy())
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    weights = [m.weight.detach().numpy()[:N_FEATURES] if i == len(linears) - 1 else m.weight.detach().numpy()
               for i, m in enumerate(linears)]
    biases = [m.bias.detach().numpy()[:N_FEATURES] if i == len(linears) - 1 else m.bias.detach().numpy()
              for i, m in enumerate(linears)]

    def torch_call() -> Any:
        with torch.no_grad():
            return net(xt)

    ref = torch_call().numpy()[0, :N_FEATURES].astype(np.float64)
    xbuf, work, idx = lean.scratch()
    y = np.zeros(N_FEATURES, dtype=np.float32)
    wk = work[:2 * int(lean.dims.max())]
    mlp_forward(lean.params, lean.dims, lean.offsets, z1, wk, idx, y)
    tick, prepared_commit = _streaming_paths(lean, side, hist, w, repeats)
    own_rows = hist[:, 0] if side == "human" else hist[:, 1]
    rem_rows = hist[:, 1] if side == "human" else hist[:, 0]
    cfg = np.array([w, 4 * w, int(side == "human"), int(predictor.spec.sees_own_next), int(lean.residual)], dtype=np.int64)
    own_ring, rem_ring = own_rows.copy(), rem_rows.copy()
    pred = np.zeros(N_FEATURES)
    row = 3 * w

    def lean_predict() -> Any:
        predict_ring(own_ring, rem_ring, row, cfg, lean.norm, lean.params, lean.dims, lean.offsets, xbuf, work, idx, pred)

    load_np, run_np = _numpy_path(weights, biases)
    np_out = load_np(z1).astype(np.float64)
    ort_call, ort_out = _onnx_path(weights, biases, z1)
    ort_call()
    timings = {
        "stream tick": (tick(), np.nan),
        "prepared commit": (prepared_commit(), np.nan),
        "lean predict": (time_calls(lean_predict, repeats), np.nan),
        "lean forward": (time_calls(lambda: mlp_forward(lean.params, lean.dims, lean.offsets, z1, wk, idx, y), repeats),
                         float(np.abs(y.astype(np.float64) - ref).max())),
        "numpy": (time_calls(run_np, repeats), float(np.abs(np_out - ref).max())),
        "onnxruntime": (time_calls(ort_call, repeats), float(np.abs(ort_out[0].astype(np.float64) - ref).max())),
        "torch eager": (time_calls(torch_call, max(100, repeats // 5), warmup=50), 0.0),
        "call floor": (time_calls(lambda: _empty(lean.params, lean.dims, lean.offsets, z1, wk, idx, y), repeats), np.nan),
    }
    torch_median = float(np.median(timings["torch eager"][0]))
    for path, (ns, diff) in timings.items():
        med = float(np.median(ns))
        rows.append(BenchRow(side, path, med / 1e3, float(np.percentile(ns, 99)) / 1e3, torch_median / med, diff))
    fwd = float(np.median(timings["lean forward"][0]))
    call = float(np.median(timings["call floor"][0]))
    flop_floor = 2.0 * lean.macs / gflops
    floors = {"dense_macs": float(lean.macs), "call_floor_us": call / 1e3, "flop_floor_us": flop_floor / 1e3,
                    "kernel_gflops": 2.0 * lean.macs / max(fwd - call, 1.0),
                    "forward_over_floor": fwd / (flop_floor + call)}
    log.debug("bench %s done", side)
    return rows, floors

