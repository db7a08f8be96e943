"""Loss concealment: one compiled concealer protocol (:mod:`lefo.conceal.kernel`) shared by the
closed-loop simulator, the replay of recorded traces with an information boundary, and the
streaming receiver.

Modules: :mod:`~lefo.conceal.kernel` (the protocol and its dispatch), ``k_linear`` / ``k_lean``
(the kinds), :mod:`~lefo.conceal.loop` (closed-loop runs, the losses inside the simulator's loop),
:mod:`~lefo.conceal.replay` (recordings behind an information boundary), :mod:`~lefo.conceal.run`
(the result types), :mod:`~lefo.conceal.session` (every method in the mode the source allows),
:mod:`~lefo.conceal.shadow` (the operator's ``mirror`` given a copy of the robot's concealer).
The transport the loop uses is :mod:`lefo.network.transport`."""

from .._callable import make_callable

make_callable(__name__)  # lefo.conceal(...) is lefo.api.conceal (see lefo._callable)
