"""The analysis cells: the Taylor bound along a trace (Fig. 3), its parameter space (Fig. 4),
and loss concealment through a lossy channel.

- ``bound_cell``: :func:`lefo.bound.verify.verify_bound` on run 0's human-side (leader)
  network, online updates along the part of the trace it was not trained on;
- ``sweep_cell``: one point of Fig. 4, :func:`lefo.bound.sweep.run_sweep` with one setting;
- ``conceal_cell``: the concealment sweep of one dataset, closed loop for a simulated dataset,
  the replay with the information boundary for a trace from a file (:mod:`lefo.conceal.sweep`).
"""

from __future__ import annotations

from typing import Any

from ..conceal.loop import DEFAULT_TRANSPORT
from ..conceal.sweep import SweepConfig
from ..conceal.sweep import run_sweep as run_conceal_sweep
from ..conceal.sweep_tables import to_json
from ..realtime.sweep import REPLAY_TRANSPORT, runner_for, usable_methods
from .cells import TRACE_FILE, load_trace

__all__ = ["bound_cell", "sweep_cell", "conceal_cell"]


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


def conceal_cell(params: dict[str, Any], inputs: dict[str, Any], ctx) -> dict[str, Any]:
    """The concealment sweep of one dataset (:mod:`lefo.conceal.sweep`): every (loss rate, mean
    burst, seed), every method that conceals in a running system, both receivers.

    A simulated dataset runs in the closed loop (:func:`lefo.realtime.sweep.closed_loop_runner`:
    the losses inside the simulator's loop, the loss-free run as the reference); a trace from a
    file is replayed with the information boundary (:func:`lefo.realtime.sweep.replay_runner`).
    The result is the sweep's JSON (its ``mode`` names which) plus ``notes`` on the methods left out.
    """
    source = params["source"]
    if source.get("source") == "sim":
        mode, name, duration = "closed-loop", source["name"], source.get("duration_s")
    else:
        mode, name, duration = "replay", str(inputs["data"].file(TRACE_FILE)), None
    guard = params.get("guard", 0.5)
    given = None if params["methods"] is None else tuple(params["methods"])
    methods, notes = usable_methods(mode, name, given, guard, strict=False)
    config = SweepConfig(mode=mode, sources=(name,), methods=methods, rates=tuple(params["losses"]),
                         bursts=tuple(params["bursts"]), seeds=tuple(params["seeds"]),
                         transports=(DEFAULT_TRANSPORT.spec,) if mode == "closed-loop" else (REPLAY_TRANSPORT,),
                         duration_s=duration, guard=guard)
    result = run_conceal_sweep(config, runner_for(mode), jobs=1, progress=lambda i, n, cell: ctx.progress(i, n, "setting"))
    out = to_json(result)
    if mode == "replay":  # the cache path of the trace file is no name for a table
        label = load_trace(inputs).name
        out["config"]["sources"] = [label]
        for r in out["rows"] + out["loops"]:
            r["source"] = label
    out["notes"] = notes
    return out
