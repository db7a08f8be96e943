"""The paper's published numbers, and those of the same authors' later work, to set beside ours.

All of them were measured on the authors' *recorded* Kinaesthetic Interactions traces (a
Novint Falcon in Chai3D), not on lefo's simulated ones, and on a GPU (RTX A6000 for LeFo):
they are the bar, not a like-for-like comparison. The report labels them so.

Sources: ``lefo-mlsp2025.tex`` (abstract: the accuracy ranges of Fig. 2; Table 1: inference
time in ms per dataset and feature, copied exactly) and ``shared/notes/data-and-metrics.md``
(published figures of later work).
"""

from __future__ import annotations

from ..features import FEATURES

__all__ = ["DATASETS", "DATASET_TITLES", "FIG2_RANGE_PERCENT", "TABLE1_MS", "TABLE1_SOURCE",
           "LATER_WORK", "table1_ms"]

#: The paper's seven datasets (lefo's simulator names), in the paper's order.
DATASETS: tuple[str, ...] = (
    "drag_max_stiffness_y",
    "horizontal_movement_fast",
    "horizontal_movement_slow",
    "tap_and_hold_max_stiffness_z_fast",
    "tap_and_hold_max_stiffness_z_slow",
    "tapping_max_stiffness_yz",
    "tapping_max_stiffness_z",
)

#: The titles the paper prints for them (Table 1's row labels).
DATASET_TITLES: dict[str, str] = {
    "drag_max_stiffness_y": "Drag Max Stiffness Y",
    "horizontal_movement_fast": "Horizontal Movement Fast",
    "horizontal_movement_slow": "Horizontal Movement Slow",
    "tap_and_hold_max_stiffness_z_fast": "Tap and Hold Max Stiffness Z-Fast",
    "tap_and_hold_max_stiffness_z_slow": "Tap and Hold Max Stiffness Z-Slow",
    "tapping_max_stiffness_yz": "Tapping Max Stiffness Y-Z",
    "tapping_max_stiffness_z": "Tapping Max Stiffness Z",
}

#: Fig. 2 / abstract: LeFo accuracy (%) over all datasets and features, min and max per side.
#: Human side: its prediction of the robot's signals; robot side: of the human's.
FIG2_RANGE_PERCENT: dict[str, tuple[float, float]] = {
    "human": (80.62, 95.03),
    "robot": (70.44, 89.77),
}

TABLE1_SOURCE = "Table 1 of the paper: inference time (ms) per dataset and feature, one NVIDIA RTX A6000"

#: Table 1, exactly as printed: ms per prediction of one feature, columns position x … force z.
TABLE1_MS: dict[str, tuple[float, ...]] = {
    "drag_max_stiffness_y": (8.2, 7.5, 9.1, 6.8, 7.2, 8.5, 12.3, 11.7, 10.9),
    "horizontal_movement_fast": (6.5, 7.1, 6.9, 7.4, 6.2, 7.8, 9.5, 10.2, 8.7),
    "horizontal_movement_slow": (9.8, 10.3, 11.2, 8.9, 9.5, 10.1, 15.2, 14.7, 13.8),
    "tap_and_hold_max_stiffness_z_fast": (7.3, 6.9, 8.2, 7.1, 6.8, 7.9, 11.5, 12.1, 10.3),
    "tap_and_hold_max_stiffness_z_slow": (12.5, 13.2, 14.7, 11.8, 12.4, 13.1, 18.9, 19.5, 17.3),
    "tapping_max_stiffness_yz": (15.2, 16.8, 17.5, 14.3, 15.1, 16.4, 21.3, 22.1, 20.7),
    "tapping_max_stiffness_z": (14.7, 15.3, 16.8, 13.9, 14.6, 15.2, 20.5, 21.3, 19.8),
}

#: data-and-metrics.md: published figures of LeFo and of later work (real data, other metrics).
LATER_WORK: tuple[dict[str, str], ...] = (
    {"method": "LeFo (paper)", "accuracy": "human side 80.62–95.03 %, robot side 70.44–89.77 % (LeFo accuracy)",
     "accuracy_100": "–", "latency": "6.5–22.1 ms per feature (RTX A6000)"},
    {"method": "LeFo re-run by the same authors, Drag Max Stiffness Y", "accuracy": "82.6–86.2 %",
     "accuracy_100": "–", "latency": "12.4 ms"},
    {"method": "GP + Shapley feature value", "accuracy": "92.6–95.7 %", "accuracy_100": "–",
     "latency": "2.2 ms"},
    {"method": "DMD + Shapley mode value", "accuracy": "98.9 % (range accuracy)", "accuracy_100": "92.5 %",
     "latency": "0.056 ms (1 sample), 2 ms (100)"},
    {"method": "C-OMD (paper claim)", "accuracy": "98.6 % human, 97.3 % robot (NRMSE accuracy)",
     "accuracy_100": "–", "latency": "0.065 ms"},
    {"method": "C-OMD (their stored results, real data, force, horizon 100)", "accuracy": "–",
     "accuracy_100": "23–62 % human, 7–40 % robot", "latency": "2.3–3.1 ms (network only, GPU)"},
)

assert all(len(v) == len(FEATURES) for v in TABLE1_MS.values())


def table1_ms(dataset: str, feature: str) -> float | None:
    """The paper's ms for ``dataset`` and ``feature``; ``None`` for datasets it does not list."""
    row = TABLE1_MS.get(dataset)
    return None if row is None else row[FEATURES.index(feature)]
