"""The run result types: shapes and invariants are checked at construction."""

import numpy as np
import pytest

from lefo.conceal.run import LoopRun, ReceiverRun
from lefo.trace import Trace


def _receiver(side="human", n=5, concealed=None):
    concealed = np.zeros(n, bool) if concealed is None else concealed
    horizon = np.zeros(n, np.int64)
    k = 0
    for t in range(n):
        k = k + 1 if concealed[t] else 0
        horizon[t] = k
    return ReceiverRun(side=side, method="hold", used=np.zeros((n, 9)), true=np.ones((n, 9)),
                       concealed=concealed, horizon=horizon, scored=np.ones(n, bool))


def test_receiver_run_is_read_only_and_validated():
    rec = _receiver(concealed=np.array([0, 1, 1, 0, 1], bool))
    assert rec.remote == "robot" and len(rec) == 5
    assert rec.horizon.tolist() == [0, 1, 2, 0, 1]
    with pytest.raises(ValueError):
        rec.used[0, 0] = 1.0
    with pytest.raises(ValueError, match="horizon"):
        ReceiverRun(side="human", method="hold", used=np.zeros((3, 9)), true=np.zeros((3, 9)),
                    concealed=np.array([0, 1, 0], bool), horizon=np.zeros(3, np.int64),
                    scored=np.ones(3, bool))
    with pytest.raises(ValueError, match="true"):
        ReceiverRun(side="robot", method="hold", used=np.zeros((3, 9)), true=np.zeros((4, 9)),
                    concealed=np.zeros(3, bool), horizon=np.zeros(3, np.int64), scored=np.ones(3, bool))


def test_loop_run_needs_reference_or_boundary():
    n = 5
    trace = Trace(time=np.arange(n) * 1e-3, human=np.zeros((n, 9)), robot=np.zeros((n, 9)))
    recs = {"human": _receiver("human"), "robot": _receiver("robot")}
    with pytest.raises(ValueError, match="reference"):
        LoopRun(mode="closed-loop", trace=trace, receivers=recs, reference=None)
    with pytest.raises(ValueError, match="boundary"):
        LoopRun(mode="replay", trace=trace, receivers=recs, reference=None)
    with pytest.raises(ValueError, match="rows"):
        LoopRun(mode="replay", trace=trace, receivers={"human": _receiver("human", n=4)},
                reference=None, boundary={})
    run = LoopRun(mode="replay", trace=trace, receivers=recs, reference=None, boundary={"human": []})
    assert run.receivers["robot"].side == "robot"


def test_loss_runs_are_the_runs_of_concealed_rows():
    rec = _receiver(n=10, concealed=np.array([0, 1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool))
    starts, lengths = rec.loss_runs()
    np.testing.assert_array_equal(starts, [1, 5, 7])
    np.testing.assert_array_equal(lengths, [2, 1, 3])
