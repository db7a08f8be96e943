"""Closed-loop concealment: the losses happen inside the simulator's 1 kHz loop.

:func:`closed_loop_run` simulates one dataset twice with the same operator intent and seeds:
once with the channel's loss (Bernoulli or Gilbert–Elliott, seeded) and the receivers concealing
with their kernels, once without loss (the reference). In the lossy run the human's device displays
the concealed force and the operator's arm reacts to it; the robot's proxy follows the concealed
position — what a concealer does changes what happens next. Both runs use the same transport.

The rows a receiver scores as concealed (:attr:`ReceiverRun.concealed`) are those where it
concealed (it knew its value was stale or superseded) or where, without knowing it, it held an
older update than it would have held had none of this run's packets been lost (the plain deadband
without keep-alives never knows). The transport figures per direction (packets by kind, losses,
phantoms) are in :attr:`LoopRun.transport` (:func:`lefo.network.transport.direction_stats`).
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..network.channel import LOSS_MODELS, Channel, ChannelConfig, receive_zoh
from ..network.transport import CURRENT, TransportConfig, direction_stats
from ..sim import LinkParams, SimResult, get_scenario
from ..sim.runner import run
from .kernel import ConcealKernel, hold_kernel
from .run import LoopRun, ReceiverRun
from .shadow import pair_kernels

__all__ = ["closed_loop_run", "reference_run", "lossy_link", "WARMUP_S", "DEFAULT_TRANSPORT"]

log = logging.getLogger(__name__)

#: The transport of closed-loop concealment unless told otherwise: acknowledgements (delay 2 ms,
#: re-send after 5 ms unacknowledged) and a header-only keep-alive on every silent tick, so that a
#: receiver knows at the next tick that a packet is missing and conceals from then on. With a
#: keep-alive only after 10 ms of silence the phantom stays short (``benchmarks/transport.py --seeds 2
#: --datasets`` all nine, 10 % loss, mean bursts 1 / 5 / 20, hold: longest phantom 19 / 10 / 8 ms
#: against plain's 1078 / 1099 / 1847 ms, 5.2 / 5.5 / 7.0 % more data packets), but a receiver learns
#: of most losses only when they are over, so no concealer can act on them (measured with the
#: burst concealers: every ratio to hold about 1.0). The price of the 1 ms keep-alive is header-only
#: packets on the silent ticks (the sweep's transport table counts them beside the data packets).
DEFAULT_TRANSPORT = TransportConfig(scheme="ack", keepalive_ms=1)

#: Rows before this time are not scored (the operator's first move, the rings filling).
WARMUP_S = 0.5


def lossy_link(loss: str, loss_rate: float, burst_mean: float = 1.0, base: LinkParams | None = None) -> LinkParams:
    """``base`` (default :class:`LinkParams`) with the same loss process on both directions."""
    if loss not in LOSS_MODELS:
        raise ConfigError(f"loss must be one of {', '.join(LOSS_MODELS)}; got {loss!r}")
    base = base or LinkParams()
    if loss == "none":
        loss_rate, burst_mean = 0.0, 1.0
    kw = {"loss": loss, "loss_rate": loss_rate, "burst_mean": burst_mean if loss == "gilbert_elliott" else 1.0}
    return dataclasses.replace(base, forward=dataclasses.replace(base.forward, **kw),
                               backward=dataclasses.replace(base.backward, **kw))


def closed_loop_run(dataset: str, kernels: dict[str, ConcealKernel] | None = None, *, seed: int = 0,
                    duration: float | None = None, loss: str = "gilbert_elliott", loss_rate: float = 0.1,
                    burst_mean: float = 5.0, transport: TransportConfig | None = None,
                    link: LinkParams | None = None, reference: SimResult | None = None,
                    warmup_s: float = WARMUP_S, shadow: bool = True) -> LoopRun:
    """One closed-loop run of ``dataset`` with the receivers' ``kernels`` (a side left out holds).

    ``reference`` may pass the loss-free run of the same (dataset, seed, duration, transport,
    link) to save its simulation (see :func:`reference_run`). ``shadow``: the operator's ``mirror``
    gets a copy of the robot receiver's kernel (:func:`lefo.conceal.shadow.pair_kernels`), as both
    ends of a session can agree on; False runs the two kernels as given."""
    scenario = get_scenario(dataset)
    transport = transport or DEFAULT_TRANSPORT
    kernels = {side: (kernels or {}).get(side) or hold_kernel(side) for side in ("human", "robot")}
    if shadow:
        kernels = pair_kernels(kernels)
    lossy = lossy_link(loss, loss_rate, burst_mean, link)
    if reference is None:
        reference = reference_run(dataset, seed=seed, duration=duration, transport=transport, link=link)
    res = run(scenario, seed, duration, link=lossy, transport=transport, kernels=kernels)
    if len(reference.trace) != len(res.trace):
        raise ConfigError(f"reference has {len(reference.trace)} rows, the run {len(res.trace)}: pass the "
                          "reference of the same dataset, seed and duration")
    n = len(res.trace)
    scored = np.arange(n) >= int(round(warmup_s * 1e3))
    receivers, stats = {}, {}
    for direction, side in (("backward", "human"), ("forward", "robot")):
        rec, stats[direction] = _receiver(res, side, direction, lossy, transport, kernels[side].name, scored)
        stats[direction]["reference_data_packets"] = int(
            np.count_nonzero(getattr(reference, f"sent_{direction}")))
        receivers[side] = rec
    config: dict[str, Any] = {
        "dataset": dataset, "seed": int(seed), "duration_s": float(n * 1e-3), "loss": loss,
        "loss_rate": float(loss_rate), "burst_mean": float(burst_mean), "transport": transport.to_dict(),
        "methods": {side: k.name for side, k in kernels.items()}, "warmup_s": float(warmup_s),
        "link": lossy.to_dict(),
    }
    log.debug("closed loop %s seed %d %s %.2f/%g: %s", dataset, seed, loss, loss_rate, burst_mean,
              {d: s["concealed_ticks"] for d, s in stats.items()})
    return LoopRun(mode="closed-loop", trace=res.trace, receivers=receivers, reference=reference.trace,
                   transport=stats, boundary=None, config=config)


def reference_run(dataset: str, *, seed: int = 0, duration: float | None = None,
                  transport: TransportConfig | None = None, link: LinkParams | None = None) -> SimResult:
    """The loss-free run of ``dataset`` (same intent and seeds as every lossy run of it), holding."""
    return run(get_scenario(dataset), seed, duration, link=lossy_link("none", 0.0, 1.0, link),
               transport=transport or DEFAULT_TRANSPORT)


def _ideal_held(kinds_sent: np.ndarray, channel: ChannelConfig, n: int) -> np.ndarray:
    """The update index the receiver would hold at each tick had no packet of this run been lost
    (the same sends and the same jitter: the channel's loss stream is separate)."""
    lossless = dataclasses.replace(channel, loss="none", loss_rate=0.0, burst_mean=1.0)
    arrival = Channel(lossless).schedule(n)
    held, _, _ = receive_zoh(np.arange(n), kinds_sent, arrival)
    return held


def _receiver(res: SimResult, side: str, direction: str, link: LinkParams, transport: TransportConfig,
              method: str, scored: np.ndarray) -> tuple[ReceiverRun, dict[str, Any]]:
    trace = res.trace
    n = len(trace)
    channel = getattr(res.schedules, direction)
    sent = getattr(res, f"sent_{direction}")
    ideal = _ideal_held(sent, channel, n)
    held = np.maximum(getattr(res, f"held_{direction}"), 0)
    behind = ideal > held
    state = getattr(res, f"state_{direction}")
    concealed = behind | (state != CURRENT)
    used = res.used_human if side == "human" else res.used_robot
    true = trace.robot if side == "human" else trace.human
    wrong = behind & _would_correct(true[ideal], used, link, direction)
    arrival = getattr(res.schedules, f"{direction}_arrival")
    stats = direction_stats(getattr(res, f"kind_{direction}"), arrival, wrong, transport)
    stats["concealed_ticks"] = int(np.count_nonzero(concealed))
    stats["knew_ticks"] = int(np.count_nonzero(state != CURRENT))
    rec = ReceiverRun(side=side, method=method, used=used, true=true, concealed=concealed,
                      horizon=_run_position(concealed), scored=scored)
    return rec, stats


def _would_correct(ideal: np.ndarray, shown: np.ndarray, link: LinkParams, direction: str) -> np.ndarray:
    """Where the sender's deadband, seeing the receiver show ``shown`` instead of ``ideal``, would
    send: ‖ideal − shown‖ > max(k‖shown‖, floor) on its trigger group (forward: also the position cap)."""
    def weber(group: slice, k: float, floor: float) -> np.ndarray:
        d = np.linalg.norm(ideal[:, group] - shown[:, group], axis=1)
        return d > np.maximum(k * np.linalg.norm(shown[:, group], axis=1), floor)

    if direction == "backward":
        return weber(slice(6, 9), link.force_deadband.k, link.force_deadband.floor)
    moved = np.linalg.norm(ideal[:, 0:3] - shown[:, 0:3], axis=1) > link.position_cap_m
    return moved | weber(slice(3, 6), link.velocity_deadband.k, link.velocity_deadband.floor)


def _run_position(mask: np.ndarray) -> np.ndarray:
    """k = 1, 2, … along each run of True, 0 elsewhere."""
    idx = np.arange(mask.size)
    starts = np.where(mask & ~np.r_[False, mask[:-1]], idx, 0)
    last_start = np.maximum.accumulate(starts)
    return np.where(mask, idx - last_start + 1, 0).astype(np.int64)
