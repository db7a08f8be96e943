"""``lefo reproduce``'s command line and its ``--data`` sources (the archive layout and plain files)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lefo
from lefo.cli import main
from lefo.errors import DataError
from lefo.reproduce.cells import dataset_cell
from lefo.reproduce.execute import CellContext
from lefo.reproduce.sources import data_sources, simulated_sources

FIXTURE = Path(lefo.__file__).parent / "data" / "archive_fixture"


def test_help_runs_as_a_subprocess():
    out = subprocess.run([sys.executable, "-m", "lefo", "reproduce", "--help"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0
    for flag in ("--data", "--runs", "--quick", "--out", "--jobs", "--backend", "--address", "--quiet"):
        assert flag in out.stdout


def test_dry_run_lists_the_grid(tmp_path, capsys):
    assert main(["reproduce", "--quick", "--dry-run", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    # quick: 7 datasets × 3 runs × 2 methods trainings, 4 baselines each, 8 sweep points
    assert "train           42 cells" in text and "baseline        28 cells" in text
    assert "bound_sweep      8 cells" in text and "dataset          7 cells" in text
    assert main(["reproduce", "--dry-run", "--runs", "2", "--datasets", "holding", "--out", str(tmp_path)]) == 0
    assert "train            4 cells" in capsys.readouterr().out


def test_bad_arguments_exit_2_with_a_message(tmp_path, capsys):
    assert main(["reproduce", "--data", str(tmp_path / "nope"), "--out", str(tmp_path)]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert main(["reproduce", "--datasets", "juggling", "--dry-run", "--out", str(tmp_path)]) == 2
    assert "unknown dataset" in capsys.readouterr().err
    assert main(["reproduce", "--runs", "0", "--dry-run", "--out", str(tmp_path)]) == 2
    assert "--runs" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["reproduce", "--data", str(tmp_path / "empty"), "--out", str(tmp_path)]) == 2
    assert "no traces found" in capsys.readouterr().err


def test_archive_layout_is_mapped_to_dataset_names_and_read():
    sources, notes = data_sources(FIXTURE)
    assert sorted(sources) == ["drag_max_stiffness_y", "tapping_max_stiffness_z"]
    src = sources["tapping_max_stiffness_z"]
    assert src["source"] == "archive" and src["recording"].startswith("NoViscocity/TappingMaxStiffnessZ")
    assert src["client_file"]["size"] > 0 and notes == []


def test_dataset_cell_reads_the_archive_recording(tmp_path):
    sources, _ = data_sources(FIXTURE)
    result = dataset_cell(sources["drag_max_stiffness_y"], {}, CellContext(tmp_path, "k", "data"))
    trace = lefo.read_trace(tmp_path / "trace.parquet")
    direct = lefo.read_trace(sources["drag_max_stiffness_y"]["client"])
    assert result["samples"] == len(trace) == len(direct) and trace.name == "drag_max_stiffness_y"
    np.testing.assert_array_equal(trace.human, direct.human)
    np.testing.assert_array_equal(trace.robot, direct.robot)


def test_folder_of_files_one_dataset_each(tmp_path):
    trace = lefo.simulate("holding", seed=1, duration=0.5)
    lefo.write_trace(trace, tmp_path / "Holding Still.csv")
    lefo.write_trace(trace, tmp_path / "shearing.parquet")
    (tmp_path / "notes.txt").write_text("not a trace")
    sources, _ = data_sources(tmp_path)
    assert sorted(sources) == ["holding_still", "shearing"]
    a = sources["shearing"]
    before = a["files"]["shearing.parquet"]
    lefo.write_trace(lefo.simulate("holding", seed=2, duration=0.5), tmp_path / "shearing.parquet")
    after = data_sources(tmp_path)[0]["shearing"]["files"]["shearing.parquet"]
    assert before != after  # an edited file changes the cell's parameters (and so its key)


def test_simulated_sources_check_names():
    assert simulated_sources(("holding",), 3, None)["holding"] == {"source": "sim", "name": "holding", "seed": 3,
                                                                   "duration_s": None}
    with pytest.raises(DataError, match="unknown dataset"):
        simulated_sources(("nope",), 0, None)
