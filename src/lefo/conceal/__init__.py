"""Loss concealment: one compiled concealer protocol (:mod:`lefo.conceal.kernel`) shared by the
closed-loop simulator, the replay of recorded traces with an information boundary, and the
streaming receiver."""

from .._callable import make_callable

make_callable(__name__)  # lefo.conceal(...) is lefo.api.conceal (see lefo._callable)
