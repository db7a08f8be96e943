"""Names and order of the nine haptic features on each side, and their groups.

Order (fixed everywhere, files included): position x y z (m), velocity x y z (m/s),
force x y z (N).
"""

from __future__ import annotations

__all__ = [
    "FEATURES", "N_FEATURES", "GROUPS", "UNITS", "SIDES", "OTHER_SIDE",
    "TIME_COLUMN", "columns", "side_columns", "feature_index",
]

FEATURES: tuple[str, ...] = (
    "position_x", "position_y", "position_z",
    "velocity_x", "velocity_y", "velocity_z",
    "force_x", "force_y", "force_z",
)
N_FEATURES = len(FEATURES)

#: The paper's feature groups (p, v, f): slices into a 9-column array.
GROUPS: dict[str, slice] = {
    "position": slice(0, 3),
    "velocity": slice(3, 6),
    "force": slice(6, 9),
}
UNITS: dict[str, str] = {"position": "m", "velocity": "m/s", "force": "N"}

#: "human" is the operator (leader) side, "robot" the remote (follower) side.
SIDES: tuple[str, str] = ("human", "robot")
#: The side whose signal a side predicts: the human side predicts the robot and vice versa.
OTHER_SIDE: dict[str, str] = {"human": "robot", "robot": "human"}

TIME_COLUMN = "time"


def side_columns(side: str) -> list[str]:
    """File column names of one side, e.g. ``human_position_x … human_force_z``."""
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}; got {side!r}")
    return [f"{side}_{f}" for f in FEATURES]


def columns() -> list[str]:
    """All file columns in order: ``time``, the human side's nine, the robot side's nine."""
    return [TIME_COLUMN, *side_columns("human"), *side_columns("robot")]


def feature_index(name: str) -> int:
    """Index of a feature name (``position_x`` … ``force_z``) in a 9-column array."""
    try:
        return FEATURES.index(name)
    except ValueError:
        raise ValueError(f"unknown feature {name!r}; expected one of {', '.join(FEATURES)}") from None
