"""The operator side's copy of the robot's concealer: a ``mirror`` kernel with a shadow.

Both ends of a session agree on their concealers when it starts, so the operator side can hold a
copy of the robot side's fitted kernel. :func:`with_shadow` puts that copy inside the operator's
``mirror`` kernel (:mod:`lefo.conceal.k_shadow`): while the acknowledgements say the robot's
receiver is behind on the operator's stream, the replica's proxy follows the robot's own
concealment of the operator, computed by the copy from the rows the robot held, instead of the
rows the operator sent (which the robot never got). :func:`pair_kernels` does it for the two
receivers of one closed loop.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ConfigError
from . import k_mirror, k_shadow
from .kernel import KIND_NAMES, MIRROR, ConcealKernel

__all__ = ["with_shadow", "pair_kernels", "has_shadow"]


def has_shadow(kernel: ConcealKernel) -> bool:
    """Does this ``mirror`` kernel carry a copy of the robot's concealer?"""
    return kernel.kind == MIRROR and int(kernel.ip[-k_shadow.SHADOW_HEAD]) != k_shadow.NO_SHADOW


def with_shadow(human: ConcealKernel, robot: ConcealKernel) -> ConcealKernel:
    """``human`` (a ``mirror`` kernel without a shadow) with a copy of ``robot`` (the robot
    receiver's kernel: hold, ridge-direct or reach) as its shadow."""
    if human.kind != MIRROR or human.side != "human":
        raise ConfigError(f"a shadow of the robot's concealer goes into the operator side's mirror kernel; got "
                          f"{human.name!r} on the {human.side} side")
    if has_shadow(human):
        raise ConfigError(f"{human.name!r} already carries a shadow of the robot's concealer")
    if robot.side != "robot" or robot.kind not in k_shadow.SHADOW_KINDS:
        kinds = ", ".join(KIND_NAMES[k] for k in k_shadow.SHADOW_KINDS)
        raise ConfigError(f"the shadow runs the robot side's {kinds}; got {robot.name!r} on the {robot.side} side")
    head = human.ip[:-k_shadow.SHADOW_HEAD]
    ip_off = head.size
    st_off = human.st0.size
    header = np.array([robot.kind, ip_off, human.fp.size, st_off, robot.st0.size], dtype=np.int64)
    ip = np.concatenate([head, robot.ip.astype(np.int64), header])
    fp = np.concatenate([human.fp, robot.fp.astype(np.float64)])
    st0 = np.concatenate([human.st0, robot.st0.astype(np.float64), np.zeros(k_mirror.SHADOW_REGION)])
    return dataclasses.replace(human, ip=ip, fp=fp, st0=st0)


def pair_kernels(kernels: dict[str, ConcealKernel]) -> dict[str, ConcealKernel]:
    """The two receivers' kernels of one closed loop, the operator's ``mirror`` given a shadow of
    the robot's concealer where it can run it (else as they came)."""
    human, robot = kernels["human"], kernels["robot"]
    if human.kind == MIRROR and not has_shadow(human) and robot.kind in k_shadow.SHADOW_KINDS:
        return {**kernels, "human": with_shadow(human, robot)}
    return kernels
