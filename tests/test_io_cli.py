"""``lefo info`` and ``lefo convert`` as a user runs them (subprocess smoke tests)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from lefo.io import ARCHIVE_FIXTURE, read_trace

TAP = ARCHIVE_FIXTURE / "Dataset" / "NoViscocity" / "TappingMaxStiffnessZ" / "Recording01Client.csv"


def lefo(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lefo", *map(str, args)], capture_output=True, text=True, timeout=120)


def test_info_and_convert_round_trip(tmp_path):
    done = lefo("info", TAP)
    assert done.returncode == 0, done.stderr
    assert "samples" in done.stdout and "force_z (N)" in done.stdout and "Recording01" in done.stdout
    out = tmp_path / "tap.parquet"
    done = lefo("convert", TAP, out)
    assert done.returncode == 0, done.stderr
    assert "wrote" in done.stdout
    converted, original = read_trace(out), read_trace(TAP)
    assert np.array_equal(converted.human, original.human) and converted.params == original.params
    done = lefo("convert", out, tmp_path / "tap_npy")
    assert done.returncode == 0 and np.array_equal(read_trace(tmp_path / "tap_npy").robot, original.robot)


def test_bad_input_exits_2_with_the_message(tmp_path):
    done = lefo("info", tmp_path / "missing.csv")
    assert done.returncode == 2
    assert "missing.csv: no such file" in done.stderr and "Traceback" not in done.stderr
    done = lefo("convert", TAP, tmp_path / "out.xlsx")
    assert done.returncode == 2 and "unknown suffix '.xlsx'" in done.stderr
