"""atomic_file / atomic_files: complete new content or the old one, never a half file or a temp."""

from __future__ import annotations

import pytest

from lefo.errors import DataError
from lefo.io import atomic_file, atomic_files


def test_atomic_file_replaces_on_success(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with atomic_file(target, "w") as fh:
        fh.write("new")
        assert target.read_text() == "old"  # not visible until the block ends
    assert target.read_text() == "new"
    with atomic_file(tmp_path / "b.bin", "wb") as fh:
        fh.write(b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_atomic_file_failure_keeps_old_and_cleans_up(tmp_path, exc):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with pytest.raises(exc):
        with atomic_file(target, "w") as fh:
            fh.write("half of the new cont")
            raise exc
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_atomic_files_renames_all_or_none(tmp_path):
    (tmp_path / "x").write_text("old x")
    with pytest.raises(RuntimeError):
        with atomic_files(tmp_path, ["x", "y"]) as tmp:
            tmp["x"].write_text("new x")
            raise RuntimeError("y never written")
    assert [p.name for p in tmp_path.iterdir()] == ["x"] and (tmp_path / "x").read_text() == "old x"
    with atomic_files(tmp_path, ["x", "y"]) as tmp:
        tmp["x"].write_text("new x")
        tmp["y"].write_text("new y")
    assert (tmp_path / "x").read_text() == "new x" and (tmp_path / "y").read_text() == "new y"


def test_missing_folder_and_bad_mode(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        with atomic_file(tmp_path / "no" / "a.txt"):
            pass
    with pytest.raises(ValueError, match="mode"):
        with atomic_file(tmp_path / "a.txt", "a"):
            pass
