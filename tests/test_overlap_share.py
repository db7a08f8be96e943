"""benchmarks/overlap_share.py's row classes, on hand-made loss patterns with known answers, and
its table's ratios against the squared errors they come from."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import load_script

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "overlap_share.py"


@pytest.fixture(scope="module")
def ov():
    return load_script(SCRIPT)


def _b(s: str) -> np.ndarray:
    """A receiver's ``horizon`` from a loss pattern ("1" concealed): k = 1, 2, … along each run."""
    h = np.zeros(len(s), dtype=np.int64)
    for t, c in enumerate(s):
        h[t] = (h[t - 1] + 1 if t else 1) if c == "1" else 0
    return h


def test_run_starts(ov):
    assert ov.run_starts(_b("0011100110")).tolist() == [-1, -1, 2, 2, 2, -1, -1, 7, 7, -1]
    assert ov.run_starts(_b("1100")).tolist() == [0, 0, -1, -1]


def test_classes_by_which_loss_began_first(ov):
    # this side loses rows 3-5 and 8-9; the other side rows 0-1 and 4-5
    this, other = _b("0001110011"), _b("1100110000")
    cls = ov.classify(this, other, lag=1)
    # row 3: the other side real at 2 and 3 -> single; rows 4-5: the other's run began at 4,
    # after this one (3) -> this first; rows 8-9: the other real over the lag -> single
    assert cls[[3, 4, 5, 8, 9]].tolist() == [0, 2, 2, 0, 0]
    # the other direction's run began 2 rows before this one's, with a lag of 2 -> other first
    assert ov.classify(_b("0011"), _b("1111"), lag=2)[2:].tolist() == [1, 1]
    # ... and 1 row before it: an acknowledgement cannot have come in time -> this first
    assert ov.classify(_b("0011"), _b("0111"), lag=2)[2:].tolist() == [2, 2]
    # the other side's concealment reaches this row through the lag only
    assert ov.classify(_b("00001"), _b("10000"), lag=3)[4] == 0
    assert ov.classify(_b("00001"), _b("01000"), lag=3)[4] == 1


def test_table_ratios_come_from_the_sums(ov):
    key = lambda k, m: (5.0, "human", "force", k, m)  # noqa: E731
    sums = {key(0, "hold"): [4.0, 10], key(1, "hold"): [1.0, 2], key(2, "hold"): [4.0, 3],
            key(0, "m"): [1.0, 10], key(1, "m"): [4.0, 2], key(2, "m"): [1.0, 3]}
    line = next(row for row in ov.table(sums, "m", (5.0,)) if row.startswith("| 5 | human | force"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[3] == "0.67 / 0.13 / 0.20"          # rows 10 / 2 / 3 of 15
    assert cells[4] == "0.17 / 0.67 / 0.17"          # squared errors 1 / 4 / 1 of 6
    assert cells[5] == "0.50 / 2.00 / 0.50"          # sqrt(1/4), sqrt(4/1), sqrt(1/4)
    assert cells[6] == f"{np.sqrt(6 / 9):.3f}" and cells[7] == "0.500"
