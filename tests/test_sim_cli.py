"""Smoke tests of `lefo datasets`, `lefo simulate` and `lefo plot` in a subprocess."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from lefo.io import read_trace
from lefo.sim import DATASETS, simulate


def lefo(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lefo", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


def test_datasets_lists_every_name():
    out = lefo("datasets")
    assert out.returncode == 0, out.stderr
    for name in DATASETS:
        assert name in out.stdout


def test_simulate_writes_files_and_summary_then_plot(tmp_path):
    out = lefo("simulate", "tapping_max_stiffness_z", "--duration", "0.5", "--seed", "3",
               "--out", str(tmp_path / "data"))
    assert out.returncode == 0, out.stderr
    path = tmp_path / "data" / "tapping_max_stiffness_z.csv"
    assert path.is_file() and "tapping_max_stiffness_z" in out.stdout and "500" in out.stdout
    trace = read_trace(path)
    again = simulate("tapping_max_stiffness_z", seed=3, duration=0.5)
    np.testing.assert_array_equal(trace.human, again.human)
    np.testing.assert_array_equal(trace.robot, again.robot)
    png = tmp_path / "fig.png"
    out = lefo("plot", str(path), "--out", str(png))
    assert out.returncode == 0, out.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_all_parquet(tmp_path):
    out = lefo("simulate", "all", "--duration", "0.2", "--format", "parquet", "--out", str(tmp_path),
               "--plots", str(tmp_path / "fig"))
    assert out.returncode == 0, out.stderr
    assert sorted(p.stem for p in tmp_path.glob("*.parquet")) == sorted(DATASETS)
    assert sorted(p.stem for p in (tmp_path / "fig").glob("*.png")) == sorted(DATASETS)


def test_errors_exit_2_with_a_message(tmp_path, capsys):
    from lefo.cli import main

    assert main(["simulate", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown dataset" in err and "holding" in err
    assert main(["simulate", "holding", "--duration", "-3", "--out", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert "duration" in captured.err and captured.out == ""
    assert main(["plot", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "x.png")]) == 2
    assert "missing.csv" in capsys.readouterr().err


def test_plot_trace_contact_mask_and_errors(tmp_path):
    import pytest

    from lefo.errors import DataError
    from lefo.plotting import contact_mask, plot_trace

    trace = simulate("tap_and_hold_max_stiffness_z_fast", duration=1.0)
    mask = contact_mask(trace)
    assert mask.dtype == bool and 0.0 < mask.mean() < 1.0
    assert np.all(trace.robot[~mask, 6:9] == 0.0)
    out = plot_trace(trace, tmp_path / "t.svg", compact=False)
    assert out.read_text().lstrip().startswith("<?xml")
    with pytest.raises(DataError, match="unsupported image type"):
        plot_trace(trace, tmp_path / "t.gif")
    with pytest.raises(DataError, match="does not exist"):
        plot_trace(trace, tmp_path / "nowhere" / "t.png")
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind
