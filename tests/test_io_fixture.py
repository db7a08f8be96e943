"""The shipped archive-layout fixture: it reads, matches its generator, and regenerates bit for bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lefo.io import ARCHIVE_FIXTURE, list_archive, read_archive

from conftest import load_script

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "make_archive_fixture.py"


@pytest.fixture(scope="module")
def maker():
    return load_script(SCRIPT)


def test_fixture_is_small_and_complete():
    files = sorted(p.relative_to(ARCHIVE_FIXTURE).as_posix() for p in ARCHIVE_FIXTURE.rglob("*.csv"))
    assert files == [
        "Dataset/NoViscocity/DragMaxStiffnessY/Recording01Client.csv",
        "Dataset/NoViscocity/DragMaxStiffnessY/Recording01Server.csv",
        "Dataset/NoViscocity/TappingMaxStiffnessZ/Recording01Client.csv",
        "Dataset/NoViscocity/TappingMaxStiffnessZ/Recording01Server.csv",
    ]
    assert sum(p.stat().st_size for p in ARCHIVE_FIXTURE.rglob("*")) < 300_000


def test_fixture_reads_with_both_last_column_names(maker):
    traces = {t.name: t for t in read_archive(ARCHIVE_FIXTURE)}
    files = {r.name: {"Client": r.client, "Server": r.server} for r in list_archive(ARCHIVE_FIXTURE)}
    assert sorted(traces) == ["NoViscocity/DragMaxStiffnessY/Recording01",
                              "NoViscocity/TappingMaxStiffnessZ/Recording01"]
    tap = traces["NoViscocity/TappingMaxStiffnessZ/Recording01"]
    drag = traces["NoViscocity/DragMaxStiffnessY/Recording01"]
    assert tap.params["client_last_column"] == "PacketRate"
    assert drag.params["server_last_column"] == "ForcePacketRate"
    assert tap.params["clock_offset_s"] == pytest.approx(3.2, abs=1e-4)
    assert drag.params["clock_offset_s"] == pytest.approx(7.45, abs=1e-4)
    for trace, made in ((tap, maker.fixture_trace("tapping_max_stiffness_z")),
                        (drag, maker.fixture_trace("drag_max_stiffness_y"))):
        assert np.array_equal(trace.time, np.arange(len(trace)) / 1000.0)
        assert len(trace) >= 999
        n = len(trace)
        for side in ("human", "robot"):
            got, want = trace.side(side), made.side(side)[:n]
            # ±50 µs timestamp jitter moves a linearly interpolated sample by ≤ 0.05 of a step
            step = np.abs(np.diff(made.side(side), axis=0)).max(axis=0)[:6]
            assert (np.abs(got[:, :6] - want[:, :6]) <= 0.05 * step + 1e-12).all()
            # held force: with jitter < half a step, grid row k holds sample k when that
            # sample is stamped at or before k ms, else sample k - 1
            role = "Client" if side == "human" else "Server"
            stamps = pd.read_csv(files[trace.name][role])["Timestamp"].to_numpy()
            late = (stamps - stamps[0])[:n] > np.arange(n) * 1000
            held = np.where(late, np.arange(n) - 1, np.arange(n))
            assert late.any() and np.array_equal(got[:, 6:], made.side(side)[held, 6:])
    # both recordings hold contact (force) phases, within the Falcon's 8 N
    for trace in (tap, drag):
        force = np.abs(trace.robot[:, 6:])
        assert force.max() <= 8.0 and (force.sum(axis=1) > 0).mean() > 0.1


def test_fixture_tasks_map_to_lefo_datasets():
    assert [r.dataset for r in list_archive(ARCHIVE_FIXTURE)] == ["drag_max_stiffness_y", "tapping_max_stiffness_z"]
    assert len(list_archive(ARCHIVE_FIXTURE, task="tapping_max_stiffness_z")) == 1


def test_script_regenerates_the_same_bytes(maker, tmp_path, capsys):
    assert maker.main(["--out", str(tmp_path)]) == 0
    shipped = sorted(p.relative_to(ARCHIVE_FIXTURE) for p in ARCHIVE_FIXTURE.rglob("*") if p.is_file())
    made = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert made == shipped
    stale = [str(rel) for rel in shipped if (tmp_path / rel).read_bytes() != (ARCHIVE_FIXTURE / rel).read_bytes()]
    assert not stale, (f"the shipped fixture differs from what its script writes now ({', '.join(stale)}); "
                       "if the simulator changed on purpose, run scripts/make_archive_fixture.py and commit")
