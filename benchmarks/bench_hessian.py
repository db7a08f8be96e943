"""Benchmark: λ_max of the 12-layer, 100-unit human-side network's loss Hessian on 1 000 samples.

Prints the time of Lanczos (ARPACK ``eigsh``, which="LA") and of the shifted power iteration,
the HVPs each used, and the time of one gradient (forward + backward of the same loss) as the
baseline, measured in the same run. Goal: λ_max under 5 s on the 2-core development machine.

    .venv/bin/python benchmarks/bench_hessian.py [--samples 1000] [--dataset drag_max_stiffness_y] [--dtype float64]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def _trace(name: str | None, samples: int, window: int):
    from lefo.trace import Trace

    if name:
        try:
            import lefo
            return lefo.simulate(name, seed=0).slice(0, samples + window + 1)
        except Exception as exc:  # the simulator may be absent in a partial checkout
            print(f"(simulator unavailable: {exc}; using a synthetic trace)")
    rng = np.random.default_rng(0)
    n = samples + window + 1
    t = np.arange(n) / 1000.0
    human = np.sin(2 * np.pi * rng.uniform(0.5, 3, 9) * t[:, None]) + 0.01 * rng.standard_normal((n, 9))
    robot = 0.8 * np.roll(human, 5, axis=0)
    return Trace(time=t, human=human, robot=robot, name="synthetic")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--dataset", default="drag_max_stiffness_y")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float64")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    from lefo.bound.hessian import lambda_max, power_lambda_max
    from lefo.bound.online import SegmentData
    from lefo.bound.verify import segment_operator
    from lefo.model.losses import output_dim, side_loss
    from lefo.model.nets import build_network
    from lefo.model.normalise import Normaliser
    from lefo.model.train import TrainConfig, prepare_side

    cfg = TrainConfig()
    spec = cfg.spec("human")
    trace = _trace(args.dataset, args.samples, spec.window)
    norm = Normaliser.fit(spec.build(trace.human, trace.robot), spec, cfg.target)
    x, y = prepare_side(trace, spec, norm)
    data = SegmentData(x[: args.samples], y[: args.samples], np.arange(args.samples))
    torch.manual_seed(0)
    net = build_network(spec.input_dim, output_dim("human", "lefo"), cfg.human_depth, cfg.width, cfg.dropout)
    loss_fn = side_loss("human", "lefo", cfg.measurement_std, cfg.fidelity, cfg.mi_ridge)
    dtype = getattr(torch, args.dtype)
    n_params = sum(p.numel() for p in net.parameters())

    # Baseline: one gradient of the same loss (forward + backward), best of 5.
    params = {n: p.detach().to(dtype).clone().requires_grad_(True) for n, p in net.named_parameters()}
    xd, yd = data.x.to(dtype), data.y.to(dtype)
    net.eval()
    grad_times = []
    for _ in range(5):
        t0 = time.perf_counter()
        loss = loss_fn(torch.func.functional_call(net, params, (xd,)), yd)
        torch.autograd.grad(loss, list(params.values()))
        grad_times.append(time.perf_counter() - t0)
    t_grad = min(grad_times)

    t0 = time.perf_counter()
    op = segment_operator(net, loss_fn, data, dtype)
    t_graph = time.perf_counter() - t0
    t0 = time.perf_counter()
    top = lambda_max(op, tol=1e-6)
    t_lanczos = time.perf_counter() - t0
    t0 = time.perf_counter()
    power = power_lambda_max(op, tol=1e-6, maxiter=3000)
    t_power = time.perf_counter() - t0
    t0 = time.perf_counter()
    warm = lambda_max(op, v0=top.vector, tol=1e-6)
    t_warm = time.perf_counter() - t0

    print(f"human network: 12 x 100 ReLU, {n_params} parameters, {len(data)} samples ({trace.name}), {args.dtype}, "
          f"{args.threads} thread(s), He init")
    print(f"one gradient (baseline):      {t_grad * 1e3:8.1f} ms")
    print(f"gradient graph (create_graph): {t_graph * 1e3:7.1f} ms")
    print(f"lambda_max Lanczos:  {top.value:+.6e}  {t_lanczos:6.2f} s  {top.n_hvp:4d} HVPs  "
          f"residual {top.residual:.2e}  converged={top.converged}  ({t_lanczos / t_grad:.0f} x one gradient)")
    print(f"lambda_max power:    {power.value:+.6e}  {t_power:6.2f} s  {power.n_hvp:4d} HVPs  "
          f"residual {power.residual:.2e}  converged={power.converged}  ({t_power / t_grad:.0f} x one gradient)")
    print(f"Lanczos warm start:  {warm.value:+.6e}  {t_warm:6.2f} s  {warm.n_hvp:4d} HVPs  (v0 = previous eigenvector)")
    print(f"relative difference Lanczos vs power: {abs(top.value - power.value) / abs(top.value):.2e}")
    total = t_graph + t_lanczos
    print(f"lambda_max total {total:.2f} s (goal < 5 s): {'met' if total < 5 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
