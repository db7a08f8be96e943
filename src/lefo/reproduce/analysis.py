"""The analysis cells: the Taylor bound along a trace (Fig. 3), its parameter space (Fig. 4),
and loss concealment through a lossy channel.

- ``bound_cell``: :func:`lefo.bound.verify.verify_bound` on run 0's human-side (leader)
  network, online updates along the part of the trace it was not trained on;
- ``sweep_cell``: one point of Fig. 4, :func:`lefo.bound.sweep.run_sweep` with one setting;
- ``conceal_cell``: :func:`lefo.realtime.conceal.conceal_trace` on the test part with every
  method behind the same :class:`~lefo.realtime.StreamingPredictor` interface (LeFo through
  the lean path of run 0's checkpoints, the baselines fitted on the training part); the
  cell of the report's stretch plot also keeps the signals of one stretch.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..features import FEATURES, GROUPS, OTHER_SIDE, SIDES
from ..metrics import scored_features
from .cells import load_trace

__all__ = ["bound_cell", "sweep_cell", "conceal_cell", "stretch_window"]

STRETCH_ROWS = 400


def bound_cell(params: dict[str, Any], inputs: dict[str, Any], ctx) -> dict[str, Any]:
    """Fig. 3 quantities at every online update step of the human side (Eqs. 24–29)."""
    from ..bound.online import OnlineConfig
    from ..bound.verify import verify_bound
    from ..model import load_checkpoint

    trace = load_trace(inputs)
    side = params.get("side", "human")
    predictor = load_checkpoint(inputs["model"].dir / side)
    # a short trace (e.g. a 1 s recording) gets shorter segments: at least 3 in the untrained 30 %
    untrained_from = trace.split_indices()[0]
    segment = min(int(params["segment"]), max(predictor.spec.window + 2, (len(trace) - untrained_from) // 3))
    online = OnlineConfig(segment_len=segment, update_steps=int(params["updates"]), seed=int(params["seed"]))
    res = verify_bound(trace, predictor=predictor, side=side, online=online, max_segments=None if params["steps"] is None else int(params["steps"]),
                       progress=lambda i, n: ctx.progress(i, n, "update step"))
    a = res.arrays
    steps = [{"L": float(a["actual"][i]), "second_order": float(a["second_order"][i]),
              "bound": float(a["bound"][i]), "first_order": float(a["first_order"][i]),
              "higher_order": float(a["higher_order"][i]), "lambda_max": float(a["lambda_max"][i]),
              "step_sq": float(a["step_sq"][i]), "holds": bool(a["holds"][i]), "reason": res.reasons[i]}
             for i in range(res.n_steps)]
    summary = res.summary()
    failed = {k: v for k, v in summary["reasons"].items() if k != "held" and v}
    why = ("held at every step" if not failed else
           "; ".join(f"{v} step(s): {k} terms carry the excess" for k, v in failed.items()))
    return {"side": side, "steps": steps, "fraction_held": res.fraction_held, "why": why, "summary": summary,
            "spectrum": res.spectrum, "n_params": res.n_params, "segment": segment}


def sweep_cell(params: dict[str, Any], inputs: dict[str, Any], ctx) -> dict[str, Any]:
    """One point of Fig. 4: train under ``setting`` on two segments; λ_max, ‖Δθ‖², measured L."""
    from ..bound.sweep import SweepSetting, run_sweep
    from ..model import TrainConfig

    trace = load_trace(inputs)
    setting = SweepSetting(**params["setting"])
    train_rows = trace.split_indices()[0]
    segment = min(int(params["segment"]), train_rows // 2)  # two segments must fit in the training part
    res = run_sweep(trace, settings=[setting], jobs=1, side=params.get("side", "human"),
                    segment_len=segment, base=TrainConfig(**params.get("base", {})),
                    seed=int(params["seed"]))
    p = res.points[0]
    return {"setting": setting.name, "lambda_max": p["lambda_max"], "dtheta_sq": p["step_sq"], "L": p["actual"],
            "bound": p["bound"], "first_order": p["first_order"], "second_order": p["second_order"],
            "held": bool(p["holds"]), "lambda_converged": bool(p["lambda_converged"]), "n_hvp": p["n_hvp"],
            "segment": segment}


def stretch_window(concealed: np.ndarray, rows: int = STRETCH_ROWS) -> slice:
    """Rows around the longest run of concealed samples (the most telling stretch to draw)."""
    n = concealed.shape[0]
    if not concealed.any() or n <= rows:
        return slice(0, min(n, rows))
    edges = np.diff(np.concatenate([[0], concealed.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    i = int(np.argmax(stops - starts))
    mid = (starts[i] + stops[i]) // 2
    a = int(np.clip(mid - rows // 2, 0, n - rows))
    return slice(a, a + rows)


def _rows(res, loss: float, burst: float, keep: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """``keep[side]``: (9,) bool, the features of its target that are averaged (present, not constant)."""
    rows = []
    for side, methods in res.scores.items():
        for method, subsets in methods.items():
            row = {"side": side, "method": method, "loss": loss, "burst": burst,
                   "concealed_rows": subsets["concealed"]["rows"]}
            for subset, key in (("all", "accuracy"), ("concealed", "accuracy_concealed")):
                m = subsets[subset].get("metrics")
                row[key] = float(np.mean(np.asarray(m["accuracy"])[keep[side]])) if m and keep[side].any() else None
            m = subsets["concealed"].get("metrics")
            row["nrmse_accuracy_concealed"] = (float(np.mean(np.asarray(m["nrmse_accuracy"])[keep[side]]))
                                               if m and keep[side].any() else None)
            row["rmse_force_concealed_n"] = subsets["concealed"].get("rmse_group", {}).get("force")
            rows.append(row)
    return rows


def _stretch(res, test) -> dict[str, Any]:
    side = "human"  # the operator's receiver: the robot's force is what the hand feels
    concealed = ~res.arrived[side]
    sl = stretch_window(concealed)
    remote = res.true[side]
    forces = GROUPS["force"]
    feat = forces.start + int(np.argmax(remote[sl, forces].std(axis=0)))
    return {"side": side, "sender": OTHER_SIDE[side], "feature": FEATURES[feat], "unit_label": f"{FEATURES[feat]} (N)",
            "time_s": (test.time[sl] - test.time[0]).tolist(), "truth": remote[sl, feat].tolist(),
            "lost": concealed[sl].tolist(),
            "methods": {m: used[sl, feat].tolist() for m, used in res.used[side].items()}}


def conceal_cell(params: dict[str, Any], inputs: dict[str, Any], ctx) -> dict[str, Any]:
    """The concealment sweep of one dataset: every (loss rate, mean burst), every method, both receivers.

    The baselines are fitted once on the training part; each setting runs on the test part
    with its own seeded channel (all methods see the same losses).
    """
    from .. import registry
    from ..realtime import StreamingPredictor
    from ..realtime.conceal import ConcealConfig, conceal_trace
    from ..windows import WindowSpec

    trace = load_trace(inputs)
    train, val, test = trace.split()
    fitted = {(side, m): registry.fit(m, side, train, val, WindowSpec(side))
              for side in SIDES for m in params["methods"] if m != "lefo"}
    keep_features = {side: scored_features(test.side(OTHER_SIDE[side]), test.present_mask(OTHER_SIDE[side]))
                     for side in SIDES}
    settings = [(float(lo), float(b)) for lo in params["losses"] for b in params["bursts"]]
    stretch_at = tuple(params["stretch"]) if params.get("stretch") else None
    rows, channel, out = [], {}, {}
    for i, (loss, burst) in enumerate(settings):
        config = ConcealConfig(loss_rate=loss, burst_mean=burst, seed=int(params["seed"]))
        predictors: dict[str, dict[str, Any]] = {}
        for side in SIDES:
            predictors[side] = {}
            for method in params["methods"]:
                if method == "lefo":
                    sp = StreamingPredictor.from_checkpoint(inputs["model"].dir / side, max_lag=config.max_lag)
                else:
                    sp = StreamingPredictor.from_predictor(fitted[(side, method)], max_lag=config.max_lag)
                predictors[side][method] = sp
        keep = stretch_at == (loss, burst)
        res = conceal_trace(test, predictors, config, keep_signals=keep)
        rows += _rows(res, loss, burst, keep_features)
        channel[f"loss={loss:g} burst={burst:g}"] = res.channel
        if keep:
            out["stretch"] = {**_stretch(res, test), "loss": loss, "burst": burst}
        ctx.progress(i + 1, len(settings), "setting")
    out.update({"rows": rows, "channel": channel})
    return out
