"""Loss concealment: one compiled concealer protocol (:mod:`lefo.conceal.kernel`) shared by the
closed-loop simulator, the replay of recorded traces with an information boundary, and the
streaming receiver."""
