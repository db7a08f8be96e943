"""The Trace data model: validation, split, slicing."""

import numpy as np
import pytest

from lefo.errors import DataError
from lefo.features import FEATURES, GROUPS, columns, feature_index, side_columns
from lefo.trace import Trace


def make(n=100, seed=0):
    rng = np.random.default_rng(seed)
    return Trace(np.arange(n) / 1000.0, rng.normal(size=(n, 9)), rng.normal(size=(n, 9)), name="t")


def test_feature_layout():
    assert len(FEATURES) == 9 and FEATURES[0] == "position_x" and FEATURES[-1] == "force_z"
    assert [FEATURES[i] for i in range(9)[GROUPS["velocity"]]] == ["velocity_x", "velocity_y", "velocity_z"]
    assert columns()[:2] == ["time", "human_position_x"] and columns()[-1] == "robot_force_z"
    assert len(columns()) == 19 and side_columns("robot")[6] == "robot_force_x"
    assert feature_index("force_y") == 7
    with pytest.raises(ValueError, match="unknown feature"):
        feature_index("torque_x")


def test_arrays_are_read_only_copies():
    tr = make()
    assert tr.human.dtype == np.float64 and not tr.human.flags.writeable
    with pytest.raises(ValueError):
        tr.robot[0, 0] = 1.0


def test_chronological_split_70_10_20():
    tr = make(1000)
    train, val, test = tr.split()
    assert (len(train), len(val), len(test)) == (700, 100, 200)
    assert train.time[-1] < val.time[0] < val.time[-1] < test.time[0]
    np.testing.assert_array_equal(test.human, tr.human[800:])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(human=np.zeros((10, 6))), "human must have shape"),
        (dict(robot=np.zeros((9, 9))), "robot has 9 rows but time has 10"),
        (dict(time=np.r_[0.0, 0.001, 0.001, *np.arange(3, 10) / 1000]), "strictly increasing; row 2"),
    ],
)
def test_bad_shapes_and_times(kwargs, message):
    base = dict(time=np.arange(10) / 1000.0, human=np.zeros((10, 9)), robot=np.zeros((10, 9)))
    base.update(kwargs)
    with pytest.raises(DataError, match=message):
        Trace(**base)


def test_nan_is_named_by_side_feature_and_row():
    h = np.zeros((10, 9))
    h[4, 7] = np.nan
    with pytest.raises(DataError, match=r"human force_y at row 4"):
        Trace(np.arange(10) / 1000.0, h, np.zeros((10, 9)))


def test_require_length_names_purpose():
    with pytest.raises(DataError, match="training needs at least 500"):
        make(100).require_length(500, "training")


def test_callers_arrays_stay_writable():
    h = np.zeros((5, 9))
    tr = Trace(np.arange(5) / 1000.0, h, np.zeros((5, 9)))
    assert h.flags.writeable
    h[0, 0] = 1.0  # the caller may still write its array …
    assert tr.human[0, 0] == 0.0  # … and the trace holds its own copy: it does not move
