"""The network between the two sides: Weber perceptual deadband codec and lossy channel.

:mod:`lefo.network.deadband` decides which samples are sent (Weber rule with a floor);
:mod:`lefo.network.channel` delays, jitters, loses and duplicates them per direction and
reconstructs what the receiver holds (zero-order hold).
"""

from __future__ import annotations

from lefo.network.channel import (
    JITTER_MODELS,
    LOSS_MODELS,
    Channel,
    ChannelConfig,
    arrival_table,
    bernoulli_loss,
    burst_lengths,
    ge_parameters,
    gilbert_elliott_loss,
    netem_gemodel,
    receive_zoh,
    zoh_deliver,
)
from lefo.network.deadband import (
    DeadbandConfig,
    DeadbandEncoder,
    apply_deadband,
    deadband_mask,
    deadband_step,
    packet_rate_reduction,
    weber_should_send,
)

__all__ = [
    "DeadbandConfig",
    "DeadbandEncoder",
    "weber_should_send",
    "deadband_step",
    "deadband_mask",
    "apply_deadband",
    "packet_rate_reduction",
    "JITTER_MODELS",
    "LOSS_MODELS",
    "ChannelConfig",
    "Channel",
    "ge_parameters",
    "netem_gemodel",
    "bernoulli_loss",
    "gilbert_elliott_loss",
    "receive_zoh",
    "arrival_table",
    "zoh_deliver",
    "burst_lengths",
]
