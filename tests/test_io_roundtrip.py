"""Write → read round trips in every format, dispatch by path, and atomic writes."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays as float_arrays

from lefo.errors import DataError
from lefo.features import columns
from lefo.io import read_trace, write_trace
from lefo.io import arrays, tabular
from lefo._files import TEMP_SUFFIX
from lefo.trace import Trace


def make_trace(n: int = 300, seed: int = 1, name: str = "demo") -> Trace:
    rng = np.random.default_rng(seed)
    # values spanning many magnitudes, so a lossy float format would show
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-1, 1e-1, 1e-1, 1.0, 1.0, 1e2])
    return Trace(time=np.arange(n) / 1000.0, human=rng.normal(size=(n, 9)) * scale,
                 robot=rng.normal(size=(n, 9)) * scale / 3, name=name, seed=seed,
                 params={"scenario": "x", "stiffness_n_per_m": 1200.0, "nested": {"a": [1, 2]}})


def assert_same(a: Trace, b: Trace) -> None:
    assert np.array_equal(a.time, b.time)
    assert np.array_equal(a.human, b.human)
    assert np.array_equal(a.robot, b.robot)
    assert (a.name, a.sample_rate_hz, a.seed, a.params) == (b.name, b.sample_rate_hz, b.seed, b.params)


@pytest.mark.parametrize("target", ["t.csv", "t.parquet", "t.pq", "t_npy"])
def test_round_trip_is_exact(tmp_path, target):
    trace = make_trace()
    out = write_trace(trace, tmp_path / target)
    assert_same(read_trace(out), trace)
    assert not list(tmp_path.rglob(f"*{TEMP_SUFFIX}"))


def test_csv_layout_metadata_line_and_columns(tmp_path):
    trace = make_trace(n=5)
    path = write_trace(trace, tmp_path / "t.csv")
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# lefo: ")
    meta = json.loads(lines[0][len("# lefo: "):])
    assert meta["name"] == "demo" and meta["seed"] == 1 and meta["sample_rate_hz"] == 1000.0
    assert lines[1].split(",") == columns()
    assert len(lines) == 2 + 5


def test_plain_csv_without_metadata_any_column_order(tmp_path):
    trace = make_trace(n=50)
    data = np.column_stack([trace.time, trace.human, trace.robot])
    frame = pd.DataFrame(data, columns=columns())
    frame = frame[list(reversed(columns()))]  # someone else's export: other order, no metadata
    path = tmp_path / "export.csv"
    frame.to_csv(path, index=False)
    got = read_trace(path)
    assert np.array_equal(got.human, trace.human) and np.array_equal(got.robot, trace.robot)
    assert got.name == "export" and got.seed is None and got.params == {}
    assert got.sample_rate_hz == 1000.0


def test_plain_parquet_without_metadata(tmp_path):
    trace = make_trace(n=20)
    frame = pd.DataFrame(np.column_stack([trace.time, trace.human, trace.robot]), columns=columns())
    frame.to_parquet(tmp_path / "p.parquet", index=False)
    got = read_trace(tmp_path / "p.parquet", sample_rate_hz=500.0)
    assert np.array_equal(got.robot, trace.robot) and got.name == "p" and got.sample_rate_hz == 500.0


def test_npy_folder_without_time_uses_sample_rate(tmp_path):
    trace = make_trace(n=40)
    folder = tmp_path / "rec"
    folder.mkdir()
    np.save(folder / "human.npy", trace.human)
    np.save(folder / "robot.npy", trace.robot)
    got = read_trace(folder)
    assert np.array_equal(got.time, np.arange(40) / 1000.0)
    assert np.array_equal(got.human, trace.human) and got.name == "rec"
    got = read_trace(folder / "robot.npy", sample_rate_hz=250.0)
    assert got.time[1] == 1 / 250.0


@pytest.mark.parametrize("how", ["human_file", "robot_file", "stem", "folder"])
def test_npy_stem_pairs(tmp_path, how):
    trace = make_trace(n=30)
    np.save(tmp_path / "run7_human.npy", trace.human)
    np.save(tmp_path / "run7_robot.npy", trace.robot)
    np.save(tmp_path / "run7_time.npy", trace.time * 2)
    path = {"human_file": tmp_path / "run7_human.npy", "robot_file": tmp_path / "run7_robot.npy",
            "stem": tmp_path / "run7", "folder": tmp_path}[how]
    got = read_trace(path)
    assert got.name == "run7"
    assert np.array_equal(got.time, trace.time * 2)
    assert np.array_equal(got.human, trace.human) and np.array_equal(got.robot, trace.robot)


def test_npy_integer_arrays_are_accepted(tmp_path):
    np.save(tmp_path / "human.npy", np.arange(18, dtype=np.int32).reshape(2, 9))
    np.save(tmp_path / "robot.npy", np.ones((2, 9), dtype=np.int64))
    got = read_trace(tmp_path)
    assert got.human.dtype == np.float64 and got.human[1, 0] == 9.0


def test_write_into_existing_npy_folder_replaces_files(tmp_path):
    write_trace(make_trace(n=10, seed=1), tmp_path / "f")
    second = make_trace(n=12, seed=2)
    write_trace(second, tmp_path / "f")
    assert_same(read_trace(tmp_path / "f"), second)


def test_write_rejects_unknown_suffix_and_archive_names(tmp_path):
    with pytest.raises(DataError, match=r"t\.xlsx.*unknown suffix '\.xlsx'"):
        write_trace(make_trace(), tmp_path / "t.xlsx")
    with pytest.raises(DataError, match="write_archive_recording"):
        write_trace(make_trace(), tmp_path / "aClient.csv")
    with pytest.raises(DataError, match="folder .* does not exist"):
        write_trace(make_trace(), tmp_path / "missing" / "t.csv")


# --- atomic writes: a serialiser that fails midway leaves no half file ---------------------

def _fail_after_some_bytes(trace, fh):
    fh.write("# lefo: {" if "b" not in getattr(fh, "mode", "") else b"PAR1partial")
    fh.flush()
    raise OSError("disk full (simulated)")


@pytest.mark.parametrize("suffix,hook", [(".csv", "_serialise_csv"), (".parquet", "_serialise_parquet")])
def test_interrupted_write_leaves_no_file(tmp_path, monkeypatch, suffix, hook):
    monkeypatch.setattr(tabular, hook, _fail_after_some_bytes)
    target = tmp_path / f"t{suffix}"
    with pytest.raises(OSError, match="simulated"):
        write_trace(make_trace(), target)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix,hook", [(".csv", "_serialise_csv"), (".parquet", "_serialise_parquet")])
def test_interrupted_write_keeps_old_file(tmp_path, monkeypatch, suffix, hook):
    target = tmp_path / f"t{suffix}"
    old = make_trace(seed=5)
    write_trace(old, target)
    before = target.read_bytes()
    monkeypatch.setattr(tabular, hook, _fail_after_some_bytes)
    with pytest.raises(OSError, match="simulated"):
        write_trace(make_trace(seed=6), target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == [target.name]


def test_interrupted_npy_write_keeps_every_old_file(tmp_path, monkeypatch):
    folder = tmp_path / "f"
    old = make_trace(seed=5)
    write_trace(old, folder)
    calls = []
    real_save = arrays._save

    def save_then_fail(path, array):
        calls.append(path)
        real_save(path, array)
        if len(calls) == 2:  # human.npy complete, robot.npy complete, time.npy never written
            raise KeyboardInterrupt

    monkeypatch.setattr(arrays, "_save", save_then_fail)
    with pytest.raises(KeyboardInterrupt):
        write_trace(make_trace(seed=6), folder)
    assert_same(read_trace(folder), old)
    assert sorted(p.name for p in folder.iterdir()) == ["human.npy", "lefo.json", "robot.npy", "time.npy"]


def test_written_files_get_umask_permissions_like_open(tmp_path):
    path = write_trace(make_trace(n=3), tmp_path / "t.csv")
    with open(tmp_path / "plain", "w"):
        pass
    assert path.stat().st_mode & 0o777 == (tmp_path / "plain").stat().st_mode & 0o777


def test_excel_style_csv_with_bom_and_crlf(tmp_path):
    trace = make_trace(n=10)
    frame = pd.DataFrame(np.column_stack([trace.time, trace.human, trace.robot]), columns=columns())
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbf" + frame.to_csv(index=False, lineterminator="\r\n").encode())
    got = read_trace(path)
    assert np.array_equal(got.time, trace.time) and np.array_equal(got.robot, trace.robot)


def test_folder_with_unrelated_npy_and_an_archive_pair_reads_the_pair(tmp_path):
    from lefo.io import write_archive_recording

    write_archive_recording(make_trace(n=20), tmp_path, "r")
    np.save(tmp_path / "notes.npy", np.zeros(3))
    assert read_trace(tmp_path).name == "r"


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(values=float_arrays(np.float64, (4, 18), elements=st.floats(allow_nan=False, allow_infinity=False)))
def test_csv_round_trip_is_exact_for_any_finite_float(tmp_path, values):
    from lefo.io import ReadOptions

    trace = Trace(np.arange(4) / 1000.0, values[:, :9], values[:, 9:], name="any")
    unchecked = ReadOptions(value_limits=None)  # the plausibility check is off: every float must come back
    assert_same(read_trace(write_trace(trace, tmp_path / "any.csv"), options=unchecked), trace)
