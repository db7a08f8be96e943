"""What each player may see: the input windows of the two sides (the paper's utilities).

The paper writes the utilities as U_H(S_H(n+1), S_R(n)) and U_R(S_H(n), S_R(n)): the human
(leader) moves first, so when the human side predicts the robot's response R(n+1) it
already knows its own next sample H(n+1); the robot side (follower) knows nothing beyond n.

For a target index t (the sample to predict):
- human side (predicts ``robot[t]``): human rows t-w+1 … t (w rows, the last one its own
  next move) when ``leader_sees_next``, else t-w … t-1; robot rows t-w … t-1;
- robot side (predicts ``human[t]``): human rows t-w … t-1; robot rows t-w … t-1.

Windows are returned as (m, rows, 9) arrays for targets t = first_target … n-1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from .errors import ConfigError, DataError
from .features import N_FEATURES, OTHER_SIDE, SIDES

__all__ = ["WindowSpec", "Windows"]


@dataclass(frozen=True)
class Windows:
    """Inputs and targets of one side over a trace.

    Attributes:
        human: (m, spec.human_rows, 9) human-side samples each prediction may see.
        robot: (m, spec.robot_rows, 9) robot-side samples each prediction may see.
        target: (m, 9) the true sample to predict (of ``spec.target_side``).
        index: (m,) the row t of each target in the trace.
    """

    human: np.ndarray
    robot: np.ndarray
    target: np.ndarray
    index: np.ndarray
    target_side: str

    def __len__(self) -> int:
        return int(self.index.shape[0])

    @property
    def target_window(self) -> np.ndarray:
        """(m, window, 9) the target side's past samples (rows t-w … t-1)."""
        return self.robot if self.target_side == "robot" else self.human

    @property
    def last_target(self) -> np.ndarray:
        """(m, 9) the newest target-side sample each prediction may see (row t-1)."""
        return self.target_window[:, -1, :]


@dataclass(frozen=True)
class WindowSpec:
    """Which past samples one side's predictor sees.

    Attributes:
        side: the side that runs the predictor: ``"human"`` predicts the robot's next sample,
            ``"robot"`` predicts the human's next sample.
        window: number of past samples of each side (the paper's setting: 10).
        leader_sees_next: the human side also sees its own next sample H(n+1) (the Stackelberg
            asymmetry; switch off for the ablation). Ignored on the robot side.
    """

    side: str
    window: int = 10
    leader_sees_next: bool = True

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ConfigError(f"side must be one of {SIDES}; got {self.side!r}")
        if not isinstance(self.window, (int, np.integer)) or self.window < 1:
            raise ConfigError(f"window must be an integer >= 1; got {self.window!r}")

    @property
    def target_side(self) -> str:
        """The side whose signal is predicted."""
        return OTHER_SIDE[self.side]

    @property
    def sees_own_next(self) -> bool:
        return self.side == "human" and self.leader_sees_next

    @property
    def human_rows(self) -> int:
        return self.window

    @property
    def robot_rows(self) -> int:
        return self.window

    @property
    def input_dim(self) -> int:
        """Length of the flattened input (human rows then robot rows, row-major)."""
        return (self.human_rows + self.robot_rows) * N_FEATURES

    @property
    def first_target(self) -> int:
        """The first row t that has a full window behind it."""
        return self.window

    def build(self, human: np.ndarray, robot: np.ndarray) -> Windows:
        """All windows of a trace's two (n, 9) arrays, for targets t = first_target … n-1."""
        human = np.asarray(human, dtype=np.float64)
        robot = np.asarray(robot, dtype=np.float64)
        if human.shape != robot.shape or human.ndim != 2 or human.shape[1] != N_FEATURES:
            raise DataError(
                f"human and robot must both have shape (n, {N_FEATURES}); got {human.shape} and {robot.shape}"
            )
        n = human.shape[0]
        w = self.window
        if n <= w:
            raise DataError(
                f"a trace of {n} samples is too short for a window of {w}: it needs at least "
                f"{w + 1} samples (use a longer trace or a smaller --window)"
            )
        index = np.arange(w, n)
        # sliding_window_view(a, w, axis=0)[i] is rows i … i+w-1, shaped (9, w): move time first.
        past_h = sliding_window_view(human, w, axis=0).transpose(0, 2, 1)  # (n-w+1, w, 9)
        past_r = sliding_window_view(robot, w, axis=0).transpose(0, 2, 1)
        robot_win = past_r[:-1]  # rows t-w … t-1 for t = w … n-1
        if self.sees_own_next:
            human_win = past_h[1:]  # rows t-w+1 … t: the leader's own next move included
        else:
            human_win = past_h[:-1]
        target = (robot if self.target_side == "robot" else human)[w:]
        return Windows(
            human=np.ascontiguousarray(human_win), robot=np.ascontiguousarray(robot_win),
            target=np.ascontiguousarray(target), index=index, target_side=self.target_side,
        )

    def build_trace(self, trace) -> Windows:
        """:meth:`build` on a :class:`~lefo.trace.Trace`, without the windows whose history would
        reach across a segment start (a dataset joined from trials; :meth:`Trace.continuous_rows`)."""
        win = self.build(trace.human, trace.robot)
        if "segments" not in trace.params:
            return win
        keep = trace.continuous_rows(self.window)[win.index]
        return Windows(human=win.human[keep], robot=win.robot[keep], target=win.target[keep],
                       index=win.index[keep], target_side=win.target_side)

    def flatten(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """(m, input_dim) flat inputs: human rows then robot rows, each row-major (time, feature)."""
        m = human_win.shape[0]
        return np.concatenate([human_win.reshape(m, -1), robot_win.reshape(m, -1)], axis=1)
