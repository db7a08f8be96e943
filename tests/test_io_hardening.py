"""Readers under hostile and careless input: bounded memory, located decode errors, timestamp
units inferred (and refused when the sides disagree), gaps, header rows, date columns and
implausible magnitudes: each one a DataError naming the file and the row, or read right."""

from __future__ import annotations

import logging
import re
import tracemalloc

import numpy as np
import pandas as pd
import pytest

from lefo.cli import main
from lefo.errors import DataError
from lefo.features import columns
from lefo.io import ReadOptions, read_trace, split_at_gaps, write_archive_recording, write_trace
from lefo.io import _csv
from lefo.trace import Trace


def smooth(n: int = 400, seed: int = 0) -> Trace:
    rng = np.random.default_rng(seed)
    human = np.cumsum(rng.normal(scale=1e-4, size=(n, 9)), axis=0)
    return Trace(np.arange(n) / 1000.0, human, 0.9 * human, name="h")


def raises(path, *patterns, **kwargs) -> str:
    with pytest.raises(DataError) as info:
        read_trace(path, **kwargs)
    message = str(info.value)
    for pattern in patterns:
        assert re.search(pattern, message), f"{pattern!r} not in {message!r}"
    return message


# --- bounded memory ---------------------------------------------------------------------------

def test_a_sparse_csv_fails_at_its_first_chunk_in_bounded_memory(tmp_path):
    path = tmp_path / "sparse.csv"
    rows = 1_000_000
    with open(path, "w") as fh:  # a header, then rows of empty cells: ~19 MB of commas
        fh.write(",".join(columns()) + "\n")
        fh.write(("," * 18 + "\n") * rows)
    tracemalloc.start()
    try:
        raises(path, r"column 'time', row 0 \(line 2\)", "empty cell")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 60e6, peak  # the whole file as float64 would be 152 MB


def test_reading_stops_at_the_first_bad_chunk(tmp_path, monkeypatch):
    monkeypatch.setattr(_csv, "CHUNK_ROWS", 10)
    path = write_trace(smooth(100), tmp_path / "t.csv")
    lines = path.read_text().split("\n")
    cells = lines[2 + 5].split(",")
    lines[2 + 5] = ",".join([cells[0], "", *cells[2:]])  # row 5: an empty cell
    cells = lines[2 + 60].split(",")
    lines[2 + 60] = ",".join(["x", *cells[1:]])  # row 60: text (read as a whole, it would be reported first)
    path.write_text("\n".join(lines))
    raises(path, r"row 5 \(line 8\)", "empty cell")  # metadata line, header, then data
    monkeypatch.setattr(_csv, "CHUNK_ROWS", 1000)
    raises(path, r"row 60 \(line 63\)", "'x'")


def test_more_rows_than_the_limit_is_refused(tmp_path):
    path = write_trace(smooth(300), tmp_path / "t.csv")
    raises(path, "more than 100 data rows", "max_rows", options=ReadOptions(max_rows=100))
    assert len(read_trace(path, options=ReadOptions(max_rows=300))) == 300
    pq = write_trace(smooth(300), tmp_path / "t.parquet")
    raises(pq, "has 300 rows, more than max_rows=100", options=ReadOptions(max_rows=100))


def test_an_npy_header_claiming_1e14_rows_is_refused_before_loading(tmp_path):
    with open(tmp_path / "human.npy", "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (10**14, 9)})
        fh.write(b"\x00" * 72)
    np.save(tmp_path / "robot.npy", np.zeros((1, 9)))
    raises(tmp_path, r"human.npy: its header declares shape \(100000000000000, 9\)", "holds 72")
    np.save(tmp_path / "human.npy", np.zeros((500, 9)))
    np.save(tmp_path / "robot.npy", np.zeros((500, 9)))
    raises(tmp_path, "has 500 rows, more than max_rows=100", options=ReadOptions(max_rows=100))
    data = (tmp_path / "robot.npy").read_bytes()
    (tmp_path / "robot.npy").write_bytes(data[:-8])  # truncated by one value
    raises(tmp_path, "robot.npy: its header declares shape", "truncated")


# --- decode errors ----------------------------------------------------------------------------

def test_non_utf8_bytes_name_the_byte_and_line(tmp_path, capsys):
    path = write_trace(smooth(20), tmp_path / "t.csv")
    data = path.read_bytes()
    lines = data.split(b"\n")
    offset = len(b"\n".join(lines[:4])) + 1 + 3  # line 5, 4th byte
    path.write_bytes(data[:offset] + b"\xe9" + data[offset + 1:])
    raises(path, f"byte {offset} \\(line 5\\) is 0xe9, not UTF-8")
    for argv in (["info", str(path)], ["convert", str(path), str(tmp_path / "o.parquet")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "not UTF-8" in err and "Traceback" not in err
    assert not (tmp_path / "o.parquet").exists()
    meta_line = tmp_path / "m.csv"  # in the first line (the metadata line)
    meta_line.write_bytes(b"# lefo: {\xff}\n" + data.split(b"\n", 1)[1])
    raises(meta_line, r"byte 9 \(line 1\) is 0xff")  # b"# lefo: {" is bytes 0-8


# --- archive: units, gaps, header ------------------------------------------------------------

def archive(tmp_path, n: int = 400, **kwargs):
    return write_archive_recording(smooth(n), tmp_path, "rec", **kwargs)


def rescale(path, factor: float):
    frame = pd.read_csv(path)
    frame["Timestamp"] = frame["Timestamp"] * factor
    frame.to_csv(path, index=False)


@pytest.mark.parametrize("unit,factor", [("ns", 1000.0), ("ms", 1e-3), ("s", 1e-6)])
def test_archive_timestamp_unit_is_inferred_and_said(tmp_path, caplog, unit, factor):
    client, server = archive(tmp_path)
    reference = read_trace(client)
    for path in (client, server):
        rescale(path, factor)
    with caplog.at_level(logging.WARNING, logger="lefo"):
        trace = read_trace(client)
    assert trace.params["timestamp_unit"] == unit and len(trace) == len(reference)
    np.testing.assert_allclose(trace.human, reference.human, atol=1e-9)
    assert any(f"timestamps read as {unit}" in r.getMessage() for r in caplog.records)


def test_archive_sides_in_different_units_are_refused(tmp_path):
    client, server = archive(tmp_path)
    rescale(server, 1e-3)  # the server in ms, the client in µs
    raises(client, "recClient.csv and recServer.csv disagree on the timestamp unit", r"\(us\)", r"\(ms\)",
           "timestamp_unit")
    rescale(client, 1e-3)
    assert read_trace(client, options=ReadOptions(timestamp_unit="ms")).params["timestamp_unit"] == "ms"


def test_archive_timestamps_with_no_sampling_rate_are_refused(tmp_path):
    client, server = archive(tmp_path)
    for path in (client, server):
        rescale(path, 1e6)  # 1 s between samples in "µs"... or 1 ms in ns? neither 50 Hz–50 kHz
    rescale(server, 1e3)
    raises(client, "median timestamp step", "timestamp_unit")


def test_archive_gap_is_an_error_with_its_row_or_read_across_when_asked(tmp_path):
    client, server = archive(tmp_path)
    for path in (client, server):
        frame = pd.read_csv(path)
        frame.loc[200:, "Timestamp"] += 10**9  # a 1000 s gap after row 199
        frame.to_csv(path, index=False)
    raises(client, "recClient.csv", r"row 200 \(line 202\)", "a gap of 1e\\+09 µs", "max_gap_samples")
    # read across, the overlap would be 1000 s: bounded by max_rows, not allocated
    raises(client, "more than max_rows=100000", options=ReadOptions(max_gap_samples=None, max_rows=100_000))


def test_archive_timestamp_of_2_to_52_is_a_gap_not_a_crash(tmp_path):
    for path in archive(tmp_path):
        frame = pd.read_csv(path)
        frame.loc[399, "Timestamp"] = 2**52
        frame.to_csv(path, index=False)
    raises(path, r"row 399 \(line 401\)", "gap")
    raises(path, "4.5036e\\+09 s", "more than max_rows", options=ReadOptions(max_gap_samples=None))


def test_archive_file_without_its_header_row_is_refused(tmp_path):
    client, _ = archive(tmp_path)
    client.write_text(client.read_text().split("\n", 1)[1])
    raises(client, r"recClient.csv: line 1 \('\d+,", "not the header row", "Timestamp")


# --- lefo layouts: gaps, dates, magnitudes ---------------------------------------------------

def test_a_100_s_gap_in_a_lefo_csv_is_an_error_and_can_be_split(tmp_path):
    tr = smooth(400)
    time = tr.time.copy()
    time[250:] += 100.0
    gappy = Trace(time, tr.human, tr.robot, name="gappy")
    path = write_trace(gappy, tmp_path / "g.csv")
    raises(path, r"column 'time', row 250 \(line 253\)", "a gap of 100.001 s", "split_at_gaps")
    whole = read_trace(path, options=ReadOptions(max_gap_samples=None))
    pieces = split_at_gaps(whole)
    assert [len(p) for p in pieces] == [250, 150] and [p.name for p in pieces] == ["gappy#0", "gappy#1"]
    np.testing.assert_array_equal(pieces[1].human, tr.human[250:])
    assert split_at_gaps(tr) == [tr]
    npy = write_trace(gappy, tmp_path / "g")
    raises(npy, "time.npy", "row 250", "gap")


def test_a_parquet_datetime_column_is_refused(tmp_path):
    path = write_trace(smooth(50), tmp_path / "t.parquet")
    frame = pd.read_parquet(path)
    frame["time"] = pd.Timestamp("2025-01-01") + pd.to_timedelta(frame["time"], unit="s")
    frame.to_parquet(tmp_path / "d.parquet")
    raises(tmp_path / "d.parquet", "column 'time' holds dates or durations", "datetime64", "total_seconds")


@pytest.mark.parametrize("layout", ["t.csv", "t.parquet", "t", "rec"])
def test_implausible_magnitudes_are_refused_with_the_row(tmp_path, layout):
    tr = smooth(300)
    robot = tr.robot.copy()
    robot[123, 7] = 1e300
    bad = Trace(tr.time, tr.human, robot, name="bad")
    if layout == "rec":
        path, _ = write_archive_recording(bad, tmp_path, "rec", client_side="robot")
        raises(path, "recClient.csv", r"row 123 \(line 125\)", "1e\\+300", "beyond ±100000 N", "value_limits")
    else:
        path = write_trace(bad, tmp_path / layout)
        raises(path, "robot_force_y|'force_y'", "row 123", "1e\\+300", "beyond ±100000 N")
    limits = {"position": 1e301, "velocity": 1e301, "force": 1e301}
    got = read_trace(path, options=ReadOptions(value_limits=limits))
    assert max(got.robot.max(), got.human.max()) == 1e300


def test_read_options_are_checked():
    for kwargs, message in (({"max_rows": 0}, "max_rows"), ({"max_gap_samples": 0.5}, "max_gap_samples"),
                            ({"value_limits": {"position": 1.0}}, "value_limits"),
                            ({"timestamp_unit": "min"}, "timestamp_unit")):
        with pytest.raises(DataError, match=message):
            ReadOptions(**kwargs)


def test_a_lefo_csv_without_its_header_row_is_refused(tmp_path):
    path = write_trace(smooth(30), tmp_path / "t.csv")
    lines = path.read_text().split("\n")
    (tmp_path / "n.csv").write_text("\n".join(lines[2:]))  # neither the metadata line nor the header
    raises(tmp_path / "n.csv", "no header row", "first sample is not taken for it")
