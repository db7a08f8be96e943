"""Simulate one scenario: plan → tremor → channel schedules → the jitted loop → a :class:`Trace`.

:func:`run` returns a :class:`SimResult`: the trace plus what the loop knows and a trace
does not carry (the robot's received goal, the proxy's constraint count and stick/slip
state, both directions' packet kinds and the receivers' states, the remote rows each receiver
used, the arrival schedules), which tests and studies use. :func:`lefo.sim.simulate` is
``run(...).trace``. ``transport`` (default: the plain deadband) and ``kernels`` (the receivers'
concealers, default: hold) are what :mod:`lefo.conceal.loop` varies.

The random draws happen in a fixed order from one ``numpy.random.default_rng(seed)``:
the scenario's plan, the tremor, then the two channel seeds. Same seed, same trace, bit for bit.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any

import numpy as np

from ..conceal.kernel import ConcealKernel, hold_kernel
from ..errors import ConfigError
from ..network.deadband import packet_rate_reduction
from ..network.transport import DATA, RESEND, TransportConfig, slack_ticks
from ..trace import Trace
from .device import FalconParams, velocity_window_samples
from .link import LinkParams, Schedules, draw_schedules
from .loop import N_OUTPUTS, closed_loop
from .operator import OperatorParams, tremor
from .proxy import ContactParams
from .scenarios import Scenario

__all__ = ["SimResult", "run", "MIN_DURATION_S", "MAX_DURATION_S", "DT_S"]

log = logging.getLogger(__name__)

DT_S = 1e-3  # 1 kHz servo loop
MIN_DURATION_S = 0.05
MAX_DURATION_S = 3600.0


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated trace and the loop's internal signals (all (n,) or (n, 3) arrays)."""

    trace: Trace
    goal_m: np.ndarray  # the robot's goal: the device position it holds (ZOH of forward packets)
    hand_m: np.ndarray  # the operator's hand before quantisation
    intent_m: np.ndarray  # the operator's intended position (plan + tremor)
    constraints: np.ndarray  # int8: proxy constraint planes this tick (0 = free air)
    slipping: np.ndarray  # bool: friction state (meaningful where constraints == 1)
    sent_forward: np.ndarray  # bool: a forward data packet (position+velocity) left at t
    sent_backward: np.ndarray  # bool: a backward data packet (force) left at t
    schedules: Schedules
    transport: TransportConfig
    kind_forward: np.ndarray  # int8: packet kind of each forward slot (lefo.network.transport)
    kind_backward: np.ndarray
    held_forward: np.ndarray  # int64: the forward update index the robot holds at t (-1: none yet)
    held_backward: np.ndarray  # int64: the backward update index the human holds at t
    state_forward: np.ndarray  # int8: the robot receiver's state (current / stale / superseded)
    state_backward: np.ndarray  # int8: the human receiver's state
    heard_forward: np.ndarray  # bool: a forward packet arrived at t
    heard_backward: np.ndarray
    used_human: np.ndarray  # (n, 9): the robot row the human receiver used at t (held or concealed)
    used_robot: np.ndarray  # (n, 9): the human row the robot receiver used at t

    @property
    def in_contact(self) -> np.ndarray:
        return self.constraints > 0


def _check_seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, Integral) or int(seed) < 0:
        raise ConfigError(f"seed must be a non-negative integer; got {seed!r}")
    return int(seed)


def _check_duration(duration: object, default: float) -> float:
    if duration is None:
        return default
    if isinstance(duration, bool) or not isinstance(duration, Real) or not math.isfinite(float(duration)):
        raise ConfigError(f"duration must be a finite number of seconds; got {duration!r}")
    d = float(duration)
    if not MIN_DURATION_S <= d <= MAX_DURATION_S:
        raise ConfigError(
            f"duration must be between {MIN_DURATION_S} s and {MAX_DURATION_S:g} s; got {d!r} s "
            f"(omit it for the dataset's default length, {default:g} s)"
        )
    return d


def run(scenario: Scenario, seed: int = 0, duration: float | None = None, *,
        operator: OperatorParams | None = None, device: FalconParams | None = None,
        contact: ContactParams | None = None, link: LinkParams | None = None,
        transport: TransportConfig | None = None,
        kernels: dict[str, ConcealKernel] | None = None) -> SimResult:
    """Simulate ``scenario`` for ``duration`` seconds (default: its own) at 1 kHz.

    ``kernels`` maps a receiving side ("human" conceals robot rows, "robot" human rows) to its
    concealer; a side left out holds."""
    seed = _check_seed(seed)
    duration_s = _check_duration(duration, scenario.default_duration_s)
    operator = operator or OperatorParams()
    device = device or FalconParams()
    contact = contact or ContactParams()
    link = link or LinkParams()
    transport = transport or TransportConfig()
    kernels = _check_kernels(kernels)
    n = int(round(duration_s / DT_S))
    rng = np.random.default_rng(seed)

    plan, plan_info = scenario.plan(rng, duration_s, operator, contact.stiffness_n_per_m)
    pos, vel, _, grip = plan.render(n, DT_S)
    shake, shake_v, tremor_info = tremor(rng, n, DT_S, operator)
    intent = np.ascontiguousarray(pos + shake)
    intent_v = np.ascontiguousarray(vel + shake_v)
    if scenario.scene.inside(intent[0]).any():
        raise ConfigError(f"scenario {scenario.name!r} starts inside a solid at {intent[0].tolist()} m; "
                          "its plan must start in free space")
    schedules = draw_schedules(link, n, DT_S, rng)
    planes, boxes = scenario.scene.arrays()
    window = velocity_window_samples(device, DT_S)

    out = _outputs(n)
    closed_loop(
        intent, intent_v, np.ascontiguousarray(grip),
        np.array([operator.mass_kg, operator.damping_ns_per_m, operator.stiffness_n_per_m,
                  operator.stiffness_grip_gain, operator.damping_grip_gain]),
        np.array([device.workspace_half_width_m, device.resolution_m, device.max_force_n]),
        window, planes, boxes, contact.vector(),
        np.array([link.velocity_deadband.k, link.velocity_deadband.floor, link.position_cap_m]),
        *schedules.forward_table,
        np.array([link.force_deadband.k, link.force_deadband.floor]),
        *schedules.backward_table,
        DT_S, transport.vector(), *_slacks(link), *_kernel_args(kernels["human"]),
        *_kernel_args(kernels["robot"]), *out,
    )
    human, robot, goal, hand, constraints, slipping = out[:6]
    sent_f = np.isin(out[6], (DATA, RESEND))
    sent_b = np.isin(out[7], (DATA, RESEND))
    stats = _stats(human, robot, constraints, slipping, sent_f, sent_b)
    link_info = dataclasses.replace(link, forward=schedules.forward, backward=schedules.backward).to_dict()
    params: dict[str, Any] = {
        "source": "lefo.sim",
        "scenario": scenario.name,
        "description": scenario.description,
        "duration_s": duration_s,
        "dt_s": DT_S,
        "operator": dataclasses.asdict(operator),
        "device": dataclasses.asdict(device) | {"velocity_window_samples": window},
        "contact": contact.to_dict(),
        "scene": scenario.scene.to_dict(),
        "link": link_info,
        "transport": transport.to_dict(),
        "concealers": {side: k.name for side, k in kernels.items()},
        "plan": plan_info,
        "tremor": tremor_info,
        "stats": stats,
    }
    trace = Trace(time=np.arange(n) * DT_S, human=human, robot=robot, name=scenario.name,
                  sample_rate_hz=1.0 / DT_S, seed=seed, params=params)
    log.debug("simulated %s seed=%d: %d samples, contact %.2f, packet-rate reduction fwd %.3f bwd %.3f",
              scenario.name, seed, n, stats["contact_fraction"],
              stats["packet_rate_reduction"]["forward"], stats["packet_rate_reduction"]["backward"])
    return SimResult(trace=trace, goal_m=goal, hand_m=hand, intent_m=intent, constraints=constraints,
                     slipping=slipping, sent_forward=sent_f, sent_backward=sent_b, schedules=schedules,
                     transport=transport, kind_forward=out[6], kind_backward=out[7], held_forward=out[8],
                     held_backward=out[9], state_forward=out[10], state_backward=out[11],
                     heard_forward=out[12], heard_backward=out[13], used_human=out[14], used_robot=out[15])


def _stats(human: np.ndarray, robot: np.ndarray, constraints: np.ndarray, slipping: np.ndarray,
           sent_f: np.ndarray, sent_b: np.ndarray) -> dict[str, Any]:
    """What a simulated trace records of its run: contact and slip fractions, peak forces, the
    deadbands' packet-rate reductions."""
    on_plane = constraints == 1
    return {
        "samples": int(human.shape[0]),
        "contact_fraction": float((constraints > 0).mean()),
        "slip_fraction_of_contact": float(slipping[on_plane].mean()) if on_plane.any() else 0.0,
        "max_force_n": {"human": float(np.linalg.norm(human[:, 6:9], axis=1).max()),
                        "robot": float(np.linalg.norm(robot[:, 6:9], axis=1).max())},
        "packet_rate_reduction": {"forward": packet_rate_reduction(sent_f),
                                  "backward": packet_rate_reduction(sent_b)},
    }


def _outputs(n: int) -> tuple[np.ndarray, ...]:
    """Zeroed output arrays of :func:`closed_loop`, in its order (N_OUTPUTS of them)."""
    outs = (np.zeros((n, 9)), np.zeros((n, 9)), np.zeros((n, 3)), np.zeros((n, 3)),
            np.zeros(n, dtype=np.int8), np.zeros(n, dtype=np.bool_),
            np.zeros(n, dtype=np.int8), np.zeros(n, dtype=np.int8),
            np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64),
            np.zeros(n, dtype=np.int8), np.zeros(n, dtype=np.int8),
            np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_),
            np.zeros((n, 9)), np.zeros((n, 9)))
    assert len(outs) == N_OUTPUTS
    return outs


def _slacks(link: LinkParams) -> tuple[int, int]:
    return (slack_ticks(link.forward.delay_ms, link.forward.jitter_ms, link.forward.jitter, link.forward.pareto_shape),
            slack_ticks(link.backward.delay_ms, link.backward.jitter_ms, link.backward.jitter,
                        link.backward.pareto_shape))


def _check_kernels(kernels: dict[str, ConcealKernel] | None) -> dict[str, ConcealKernel]:
    given = dict(kernels or {})
    unknown = set(given) - {"human", "robot"}
    if unknown:
        raise ConfigError(f"kernels: unknown receiving side(s) {sorted(unknown)}; expected 'human' "
                          "(conceals robot rows) and/or 'robot' (conceals human rows)")
    out = {}
    for side in ("human", "robot"):
        k = given.get(side) or hold_kernel(side)
        if not isinstance(k, ConcealKernel):
            raise ConfigError(f"kernels[{side!r}] must be a ConcealKernel (a predictor's .kernel()); "
                              f"got {type(k).__name__}")
        if k.side != side:
            raise ConfigError(f"kernels[{side!r}] is a {k.side}-side concealer ({k.name}); it must "
                              f"be fitted for the {side} side")
        out[side] = k
    return out


def _kernel_args(k: ConcealKernel) -> tuple:
    """(kind, ip, fp, wp, st, sw, si) with fresh mutable buffers for one run."""
    st, sw, si = k.buffers()
    return (k.kind, k.ip, k.fp, k.wp, st, sw, si)
