"""Every kind of bad input gives a DataError naming the file, the column / row, expected vs found."""

from __future__ import annotations

import re

import numpy as np
import pytest

from lefo.errors import DataError
from lefo.features import columns
from lefo.io import read_trace, write_archive_recording, write_trace

from conftest import noise_trace as make_trace


def csv_lines(tmp_path, n: int = 6) -> list[str]:
    """A plain CSV in our layout (header on line 1, data from line 2), as lines."""
    path = write_trace(make_trace(n), tmp_path / "src.csv")
    lines = path.read_text().splitlines()[1:]  # drop the metadata line
    path.unlink()
    return lines


def write_lines(path, lines):
    path.write_text("\n".join(lines) + "\n")
    return path


def set_cell(line: str, col: int, value: str) -> str:
    cells = line.split(",")
    cells[col] = value
    return ",".join(cells)


def raises(path, *patterns, **kwargs):
    with pytest.raises(DataError) as info:
        read_trace(path, **kwargs)
    message = str(info.value)
    for pattern in patterns:
        assert re.search(pattern, message), f"{pattern!r} not in {message!r}"
    return message


# --- missing / empty ------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["nope.csv", "nope.parquet", "nope_human.npy", "nope", "nopeClient.csv"])
def test_missing_file(tmp_path, name):
    raises(tmp_path / name, re.escape(name), "no such file")


@pytest.mark.parametrize("name", ["e.csv", "e.parquet", "eClient.csv"])
def test_empty_file(tmp_path, name):
    (tmp_path / name).write_text("")
    if name.endswith("Client.csv"):
        (tmp_path / "eServer.csv").write_text("")
    raises(tmp_path / name, re.escape(name), "empty")


def test_header_only_csv(tmp_path):
    path = write_lines(tmp_path / "h.csv", [",".join(columns())])
    raises(path, "h.csv", "header but no data rows")


def test_metadata_line_only_csv(tmp_path):
    path = write_trace(make_trace(3), tmp_path / "m.csv")
    write_lines(path, path.read_text().splitlines()[:1])
    raises(path, "m.csv", "no header row")


def test_metadata_of_another_version(tmp_path):
    lines = csv_lines(tmp_path)
    path = write_lines(tmp_path / "v.csv", ['# lefo: {"format": "lefo-trace", "version": 9}', *lines])
    raises(path, r"v\.csv line 1", "version 9 is not supported")


def test_bad_metadata_json(tmp_path):
    lines = csv_lines(tmp_path)
    path = write_lines(tmp_path / "j.csv", ["# lefo: {not json", *lines])
    raises(path, r"j\.csv line 1", "not valid JSON")


def test_header_only_parquet(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({c: pa.array([], pa.float64()) for c in columns()}), tmp_path / "h.parquet")
    raises(tmp_path / "h.parquet", "h.parquet", "no rows")


def test_not_a_parquet_file(tmp_path):
    (tmp_path / "x.parquet").write_text("time,a\n1,2\n")
    raises(tmp_path / "x.parquet", "x.parquet", "not a readable Parquet")


# --- columns --------------------------------------------------------------------------------

def test_missing_columns(tmp_path):
    lines = [",".join(l.split(",")[:-2]) for l in csv_lines(tmp_path)]
    path = write_lines(tmp_path / "few.csv", lines)
    raises(path, "few.csv", "missing column", "robot_force_y", "robot_force_z")


def test_extra_unknown_column(tmp_path):
    lines = csv_lines(tmp_path)
    lines = [lines[0] + ",temperature"] + [l + ",20.5" for l in lines[1:]]
    path = write_lines(tmp_path / "more.csv", lines)
    raises(path, "more.csv", "unknown column", "'temperature'")


def test_duplicate_column(tmp_path):
    lines = csv_lines(tmp_path)
    lines = [lines[0] + ",time"] + [l + ",0" for l in lines[1:]]
    path = write_lines(tmp_path / "dup.csv", lines)
    raises(path, "dup.csv", "unknown column", r"'time\.1'")


def test_archive_file_under_our_name_gets_a_hint(tmp_path):
    (tmp_path / "rec.csv").write_text("Timestamp,a,b\n1,2,3\n")
    raises(tmp_path / "rec.csv", "rec.csv", "missing column", "Client.csv")


# --- cells ----------------------------------------------------------------------------------

def test_non_numeric_cell_names_column_and_row(tmp_path):
    lines = csv_lines(tmp_path)
    lines[3] = set_cell(lines[3], 7, "abc")  # column 7 is human_force_x, data row 2, line 4
    path = write_lines(tmp_path / "txt.csv", lines)
    raises(path, "txt.csv", "'human_force_x'", r"row 2 \(line 4\)", "'abc'", "expected a number")


def test_non_numeric_cell_after_metadata_line(tmp_path):
    path = write_trace(make_trace(6), tmp_path / "meta.csv")
    lines = path.read_text().splitlines()
    lines[6] = set_cell(lines[6], 0, "1,5".replace(",", ";"))  # data row 4, file line 7
    write_lines(path, lines)
    raises(path, "meta.csv", "'time'", r"row 4 \(line 7\)", "'1;5'")


@pytest.mark.parametrize("value,found", [("nan", "NaN"), ("", "empty"), ("inf", "found inf"), ("-inf", "found -inf")])
def test_nan_empty_and_infinite_cells(tmp_path, value, found):
    lines = csv_lines(tmp_path)
    lines[5] = set_cell(lines[5], 12, value)  # robot_position_z, data row 4, line 6
    path = write_lines(tmp_path / "nan.csv", lines)
    raises(path, "nan.csv", "'robot_position_z'", r"row 4 \(line 6\)", found, "finite")


def test_nan_in_parquet(tmp_path):
    trace = make_trace(8)
    write_trace(trace, tmp_path / "ok.parquet")
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "ok.parquet")
    frame = table.to_pandas()
    frame.loc[3, "human_velocity_y"] = np.inf
    frame.to_parquet(tmp_path / "inf.parquet", index=False)
    raises(tmp_path / "inf.parquet", "inf.parquet", "'human_velocity_y'", "row 3", "inf")


def test_text_column_in_parquet(tmp_path):
    import pandas as pd

    frame = pd.DataFrame(np.zeros((3, 19)), columns=columns())
    frame["time"] = ["0", "0.001", "zero"]
    frame.to_parquet(tmp_path / "s.parquet", index=False)
    raises(tmp_path / "s.parquet", "s.parquet", "'time'", "row 2", "'zero'")


# --- timestamps -----------------------------------------------------------------------------

@pytest.mark.parametrize("kind,value", [("duplicate", "0.002"), ("earlier than", "0.0005")])
def test_non_increasing_time(tmp_path, kind, value):
    lines = csv_lines(tmp_path)
    lines[4] = set_cell(lines[4], 0, value)  # data row 3 after rows 0.000, 0.001, 0.002
    path = write_lines(tmp_path / "t.csv", lines)
    raises(path, "t.csv", "'time'", r"row 3 \(line 5\)", kind, "strictly increasing")


def test_non_increasing_npy_time(tmp_path):
    trace = make_trace(5)
    np.save(tmp_path / "human.npy", trace.human)
    np.save(tmp_path / "robot.npy", trace.robot)
    np.save(tmp_path / "time.npy", np.array([0.0, 1.0, 2.0, 2.0, 3.0]))
    raises(tmp_path, "time.npy", "row 3", "duplicate")


# --- npy ------------------------------------------------------------------------------------

def test_npy_sides_of_different_length(tmp_path):
    np.save(tmp_path / "human.npy", np.zeros((10, 9)))
    np.save(tmp_path / "robot.npy", np.zeros((9, 9)))
    raises(tmp_path, "human.npy has 10 rows", "robot.npy has 9", "same length")


@pytest.mark.parametrize("shape", [(10, 6), (10,), (2, 10, 9)])
def test_npy_wrong_shape(tmp_path, shape):
    np.save(tmp_path / "human.npy", np.zeros(shape))
    np.save(tmp_path / "robot.npy", np.zeros((10, 9)))
    raises(tmp_path, "human.npy", re.escape(f"shape {shape}"), r"expected \(T, 9\)")


def test_npy_missing_partner(tmp_path):
    np.save(tmp_path / "a_human.npy", np.zeros((3, 9)))
    raises(tmp_path / "a_human.npy", "a_human.npy", "partner a_robot.npy is missing")
    np.save(tmp_path / "human.npy", np.zeros((3, 9)))
    raises(tmp_path / "human.npy", "has human.npy but not robot.npy")


def test_npy_nan_names_file_feature_and_row(tmp_path):
    robot = np.zeros((6, 9))
    robot[4, 8] = np.nan
    np.save(tmp_path / "human.npy", np.zeros((6, 9)))
    np.save(tmp_path / "robot.npy", robot)
    raises(tmp_path, "robot.npy", "'force_z'", "row 4", "NaN")


def test_npy_object_array_is_refused_without_pickle(tmp_path):
    np.save(tmp_path / "human.npy", np.array([[{"a": 1}] * 9], dtype=object), allow_pickle=True)
    np.save(tmp_path / "robot.npy", np.zeros((1, 9)))
    raises(tmp_path, "human.npy", "not a plain numeric")


def test_npy_garbage_and_time_shape(tmp_path):
    (tmp_path / "human.npy").write_bytes(b"not an array at all")
    np.save(tmp_path / "robot.npy", np.zeros((3, 9)))
    raises(tmp_path, "human.npy", "npy")
    np.save(tmp_path / "human.npy", np.zeros((3, 9)))
    np.save(tmp_path / "time.npy", np.zeros(4))
    raises(tmp_path, "time.npy", r"shape \(4,\)", r"expected \(3,\)")


def test_single_npy_and_ambiguous_folders(tmp_path):
    np.save(tmp_path / "alone.npy", np.zeros((3, 9)))
    raises(tmp_path / "alone.npy", "alone.npy", "single .npy")
    for stem in ("a", "b"):
        np.save(tmp_path / f"{stem}_human.npy", np.zeros((3, 9)))
        np.save(tmp_path / f"{stem}_robot.npy", np.zeros((3, 9)))
    raises(tmp_path, "2 npy pairs", "a, b")


# --- suffix / folders -----------------------------------------------------------------------

def test_unknown_suffix(tmp_path):
    (tmp_path / "t.xlsx").write_text("x")
    raises(tmp_path / "t.xlsx", "t.xlsx", "unknown suffix '.xlsx'", ".csv")


def test_empty_folder(tmp_path):
    raises(tmp_path, "folder without a trace")


# --- archive files --------------------------------------------------------------------------

def archive_pair(tmp_path, **kwargs):
    return write_archive_recording(make_trace(30), tmp_path, "rec", **kwargs)


def test_archive_client_without_server(tmp_path):
    client, server = archive_pair(tmp_path)
    server.unlink()
    raises(client, "recClient.csv", "partner recServer.csv is missing")
    raises(tmp_path, "partner recServer.csv is missing")


def test_archive_too_few_columns(tmp_path):
    client, _ = archive_pair(tmp_path)
    lines = client.read_text().splitlines()
    write_lines(client, [",".join(l.split(",")[:8]) for l in lines])
    raises(client, "recClient.csv", "has 8 column", "at least 10")


def test_archive_extra_columns(tmp_path):
    _, server = archive_pair(tmp_path)
    lines = server.read_text().splitlines()
    write_lines(server, [lines[0] + ",Extra"] + [l + ",1" for l in lines[1:]])
    raises(server, "recServer.csv", "has 12 columns", "'Extra'")


def test_archive_trailing_separator_is_tolerated(tmp_path):
    client, _ = archive_pair(tmp_path)
    lines = client.read_text().splitlines()
    write_lines(client, [lines[0] + ",Unnamed"] + [l + "," for l in lines[1:]])
    assert len(read_trace(client)) == 30


def test_archive_header_only(tmp_path):
    client, _ = archive_pair(tmp_path)
    write_lines(client, client.read_text().splitlines()[:1])
    raises(client, "recClient.csv", "header but no data rows")


def test_archive_non_numeric_and_nan(tmp_path):
    client, server = archive_pair(tmp_path)
    lines = server.read_text().splitlines()
    lines[3] = set_cell(lines[3], 5, "1.2.3")  # VelocityY, data row 2, line 4
    write_lines(server, lines)
    raises(client, "recServer.csv", r"column 5 \('VelocityY'\)", r"row 2 \(line 4\)", "'1.2.3'")
    lines[3] = set_cell(lines[3], 5, "nan")
    write_lines(server, lines)
    raises(client, "recServer.csv", r"column 5 \('VelocityY'\)", r"row 2 \(line 4\)", "NaN")


@pytest.mark.parametrize("kind", ["duplicate", "earlier than"])
def test_archive_non_increasing_timestamps(tmp_path, kind):
    client, _ = archive_pair(tmp_path)
    lines = client.read_text().splitlines()
    previous = int(lines[9].split(",")[0])
    lines[10] = set_cell(lines[10], 0, str(previous if kind == "duplicate" else previous - 5))
    write_lines(client, lines)
    raises(client, "recClient.csv", r"column 0 \('Timestamp'\)", r"row 9 \(line 11\)", kind, "µs")


def test_archive_sides_without_overlap(tmp_path):
    from lefo.io import read_archive_pair

    client, _ = archive_pair(tmp_path)
    with pytest.raises(DataError, match="recClient.csv.*do not overlap"):
        read_archive_pair(client, server_offset_s=10.0)


# --- too short for its use ------------------------------------------------------------------

def test_trace_too_short_for_its_use(tmp_path):
    path = write_trace(make_trace(5), tmp_path / "short.csv")
    trace = read_trace(path)
    with pytest.raises(DataError, match=r"'bad' has 5 samples; a window of 10 needs at least 11"):
        trace.require_length(11, "a window of 10")


def test_npy_without_rows(tmp_path):
    np.save(tmp_path / "human.npy", np.zeros((0, 9)))
    np.save(tmp_path / "robot.npy", np.zeros((0, 9)))
    raises(tmp_path, "human.npy", "no rows")


def test_true_false_column(tmp_path):
    lines = csv_lines(tmp_path, n=3)
    lines = [lines[0]] + [set_cell(l, 9, "True") for l in lines[1:]]
    path = write_lines(tmp_path / "b.csv", lines)
    raises(path, "b.csv", "'human_force_z'", r"row 0 \(line 2\)", "true/false")


def test_archive_empty_server(tmp_path):
    client, server = archive_pair(tmp_path)
    server.write_text("")
    raises(client, "recServer.csv", "empty")


def test_bad_reader_arguments(tmp_path):
    from lefo.errors import ConfigError

    path = write_trace(make_trace(3), tmp_path / "ok.csv")
    with pytest.raises(ConfigError, match="sample_rate_hz must be a positive number of Hz; got 0"):
        read_trace(path, sample_rate_hz=0)
    with pytest.raises(ConfigError, match="client_side must be 'human' or 'robot'; got 'left'"):
        read_trace(path, client_side="left")
