"""The recorded archive's layout: alignment and resampling against known answers, trees, names."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from lefo.errors import ConfigError, DataError
from lefo.io import (ARCHIVE_TASKS, archive_task_name, dataset_name, list_archive, read_archive,
                     read_archive_pair, read_trace, write_archive_recording)
from lefo.io.archive import ARCHIVE_HEADER
from lefo.trace import Trace

FREQ_HZ = 1.3
AMP_M = np.array([0.01, 0.02, 0.005])
STEPS_S = np.array([0.2345, 0.5, 0.7771, 1.05])  # force steps (s, true time)
STEP_FORCE_N = np.array([[0.5, 0.0, 2.0], [1.0, -1.0, 3.5], [0.0, 0.0, 0.0], [2.0, 2.0, 7.9]])


def truth(tau: np.ndarray, lag_s: float = 0.0) -> np.ndarray:
    """(n, 9): sinusoidal position, its exact derivative, piecewise-constant force."""
    w = 2 * np.pi * FREQ_HZ
    phase = w * (tau - lag_s)[:, None] + np.array([0.0, 1.0, 2.0])
    force = np.zeros((tau.shape[0], 3))
    idx = np.searchsorted(STEPS_S + lag_s, tau, side="right") - 1
    force[idx >= 0] = STEP_FORCE_N[idx[idx >= 0]]
    return np.column_stack([AMP_M * np.sin(phase), AMP_M * w * np.cos(phase), force])


def jittered_times_us(n: int, jitter_us: int, rng: np.random.Generator, start_us: int = 0) -> np.ndarray:
    """≈1 kHz sample instants (µs of true time): k·1000 + uniform jitter, the first one exact."""
    jitter = rng.integers(-jitter_us, jitter_us + 1, size=n)
    jitter[0] = 0
    return start_us + np.arange(n, dtype=np.int64) * 1000 + jitter


def write_side(path, clock_start_us: int, tau_us: np.ndarray, values: np.ndarray, last: str | None):
    frame = pd.DataFrame(values, columns=list(ARCHIVE_HEADER[1:]))
    frame.insert(0, "Timestamp", clock_start_us + tau_us)
    if last:
        frame[last] = 1000
    frame.to_csv(path, index=False)


@pytest.fixture
def jittered_pair(tmp_path):
    """Client 1.5 s, server 1.2 s, clocks 3.2 s apart, ±100 µs jitter, server lagging 7 ms."""
    rng = np.random.default_rng(42)
    tau_c = jittered_times_us(1500, 100, rng)
    tau_s = jittered_times_us(1200, 100, rng)
    write_side(tmp_path / "runClient.csv", 55_000_000, tau_c, truth(tau_c / 1e6), "PacketRate")
    write_side(tmp_path / "runServer.csv", 58_200_000, tau_s, truth(tau_s / 1e6, 0.007), "ForcePacketRate")
    return tmp_path / "runClient.csv", tau_c, tau_s


def test_offset_clocks_and_jitter_come_back_on_the_exact_grid(jittered_pair):
    client, tau_c, tau_s = jittered_pair
    trace = read_trace(client)
    # the overlap ends at the earlier last sample (µs after each file's first sample)
    assert len(trace) == min(tau_c[-1], tau_s[-1]) // 1000 + 1
    assert np.array_equal(trace.time, np.arange(len(trace)) / 1000.0)
    grid = trace.time
    h = 1.2e-3  # largest sample spacing (1 ms + 2 × 100 µs)
    w = 2 * np.pi * FREQ_HZ
    for side, lag in (("human", 0.0), ("robot", 0.007)):
        want = truth(grid, lag)
        got = trace.side(side)
        # linear interpolation error ≤ h²/8 · max|f''|
        assert np.abs(got[:, 0:3] - want[:, 0:3]).max() <= h**2 / 8 * AMP_M.max() * w**2
        assert np.abs(got[:, 3:6] - want[:, 3:6]).max() <= h**2 / 8 * AMP_M.max() * w**3
    assert trace.params["clock_offset_s"] == pytest.approx(3.2)
    assert (trace.params["client_last_column"], trace.params["server_last_column"]) == ("PacketRate", "ForcePacketRate")


def test_force_is_zero_order_held(jittered_pair):
    client, tau_c, tau_s = jittered_pair
    trace = read_archive_pair(client)
    grid_us = np.round(trace.time * 1e6).astype(np.int64)
    for side, tau, lag in (("human", tau_c, 0.0), ("robot", tau_s, 0.007)):
        samples = truth(tau / 1e6, lag)[:, 6:]
        expected = np.array([samples[max(i for i in range(len(tau)) if tau[i] <= g)]
                             for g in grid_us[::7]])  # slow reference on every 7th grid point
        assert np.array_equal(trace.side(side)[::7, 6:], expected)
        # and the held force differs from the true force only just after a step
        differs = (trace.side(side)[:, 6:] != truth(trace.time, lag)[:, 6:]).any(axis=1)
        assert differs.sum() <= len(STEPS_S)


def test_grid_samples_are_returned_exactly(tmp_path):
    rng = np.random.default_rng(3)
    n = 400
    trace = Trace(np.arange(n) / 1000.0, rng.normal(size=(n, 9)), rng.normal(size=(n, 9)), name="g")
    client, server = write_archive_recording(trace, tmp_path, "g", clock_offset_s=-12.5,
                                             packet_rate_name=None)
    assert pd.read_csv(client).shape[1] == 10  # no packet-rate column
    got = read_trace(server)
    assert np.array_equal(got.human, trace.human) and np.array_equal(got.robot, trace.robot)
    assert np.array_equal(got.time, trace.time) and got.name == "g"
    swapped = read_trace(client, client_side="robot")
    assert np.array_equal(swapped.robot, trace.human) and np.array_equal(swapped.human, trace.robot)


def test_server_offset_shifts_the_server_clock(tmp_path):
    rng = np.random.default_rng(5)
    tau_c = jittered_times_us(1000, 50, rng)
    tau_s = jittered_times_us(1000, 50, rng, start_us=250_000)  # server starts 0.25 s later
    write_side(tmp_path / "oClient.csv", 0, tau_c, truth(tau_c / 1e6), None)
    write_side(tmp_path / "oServer.csv", 9_000_000, tau_s, truth(tau_s / 1e6), None)
    trace = read_archive_pair(tmp_path / "oServer.csv", server_offset_s=0.25)
    assert len(trace) == 750  # overlap 0.25 … 0.999 s of true time
    true_time = 0.25 + trace.time
    assert np.abs(trace.human[:, :3] - truth(true_time)[:, :3]).max() < 1e-7
    assert np.abs(trace.robot[:, :3] - truth(true_time)[:, :3]).max() < 1e-7


def test_writer_jitter_and_offset(tmp_path):
    n = 500
    trace = Trace(np.arange(n) / 1000.0, np.zeros((n, 9)), np.ones((n, 9)), name="w")
    client, server = write_archive_recording(trace, tmp_path, "w", client_start_us=7_000_000,
                                             clock_offset_s=3.2, jitter_us=80, seed=9,
                                             packet_rate_name="ForcePacketRate")
    tc = pd.read_csv(client)["Timestamp"].to_numpy()
    ts = pd.read_csv(server)["Timestamp"].to_numpy()
    assert tc[0] == 7_000_000 and ts[0] == 10_200_000
    dev = tc - 7_000_000 - np.arange(n) * 1000
    assert 0 < np.abs(dev).max() <= 80 and (np.diff(tc) > 0).all()
    assert list(pd.read_csv(server).columns)[-1] == "ForcePacketRate"
    with pytest.raises(ConfigError, match="jitter_us"):
        write_archive_recording(trace, tmp_path, "x", jitter_us=600)
    with pytest.raises(ConfigError, match="packet_rate_name"):
        write_archive_recording(trace, tmp_path, "x", packet_rate_name="Rate")


def test_packet_rate_counts_changes_over_the_last_second(tmp_path):
    n = 2500
    human = np.zeros((n, 9))
    human[::10, 6] = 1.0  # force changes on 2 of every 10 rows (up, then down)
    trace = Trace(np.arange(n) / 1000.0, human, np.zeros((n, 9)))
    client, _ = write_archive_recording(trace, tmp_path, "p", packet_rate_name="ForcePacketRate")
    rate = pd.read_csv(client)["ForcePacketRate"].to_numpy()
    assert rate[1500] == 200 and rate[2499] == 200


# --- trees ----------------------------------------------------------------------------------

def build_tree(root):
    trace = Trace(np.arange(50) / 1000.0, np.zeros((50, 9)), np.zeros((50, 9)))
    for rel, stem in (("NoViscocity/TappingMaxStiffnessZ", "B"), ("NoViscocity/TappingMaxStiffnessZ", "A"),
                      ("Viscocity/DragMaxStiffnessY", "A")):
        folder = root / "Dataset" / rel
        folder.mkdir(parents=True, exist_ok=True)
        write_archive_recording(trace, folder, stem)


def test_read_archive_tree_names_and_filters(tmp_path):
    build_tree(tmp_path)
    traces = read_archive(tmp_path)
    assert [t.name for t in traces] == ["NoViscocity/TappingMaxStiffnessZ/A",
                                        "NoViscocity/TappingMaxStiffnessZ/B", "Viscocity/DragMaxStiffnessY/A"]
    assert traces[2].params["dataset"] == "drag_max_stiffness_y"
    assert traces[2].params["condition"] == "Viscocity"
    assert len(read_archive(tmp_path / "Dataset", task="tapping_max_stiffness_z")) == 2
    assert len(list_archive(tmp_path, condition="no_viscosity")) == 2
    assert [r.name for r in list_archive(tmp_path, condition="viscosity", task="Drag Max Stiffness Y")] == \
        ["Viscocity/DragMaxStiffnessY/A"]
    with pytest.raises(DataError, match="no recording matches .*tasks here: DragMaxStiffnessY, TappingMaxStiffnessZ"):
        list_archive(tmp_path, task="horizontal_movement_fast")


def test_archive_tree_errors(tmp_path):
    with pytest.raises(DataError, match="no such folder"):
        list_archive(tmp_path / "nowhere")
    (tmp_path / "Dataset").mkdir()
    with pytest.raises(DataError, match="no recordings"):
        list_archive(tmp_path)
    build_tree(tmp_path)
    orphan = tmp_path / "Dataset" / "NoViscocity" / "TappingMaxStiffnessZ" / "BClient.csv"
    orphan.unlink()
    with pytest.raises(DataError, match=r"BServer\.csv: its partner BClient\.csv is missing"):
        read_archive(tmp_path)
    with pytest.raises(DataError, match="archive tree; read it with lefo.io.read_archive"):
        read_trace(tmp_path)
    with pytest.raises(DataError, match="holds 2 archive recordings"):
        (tmp_path / "Dataset" / "Viscocity" / "DragMaxStiffnessY" / "A2Client.csv").write_text("x")
        read_trace(tmp_path / "Dataset" / "Viscocity" / "DragMaxStiffnessY")


def test_folder_with_one_pair_reads_it(tmp_path):
    build_tree(tmp_path)
    trace = read_trace(tmp_path / "Dataset" / "Viscocity" / "DragMaxStiffnessY")
    assert trace.name == "A" and len(trace) == 50


@pytest.mark.parametrize("spelling", ["TappingMaxStiffnessYZ", "tapping_max_stiffness_yz",
                                      "Tapping Max Stiffness YZ", "tapping-max-stiffness-YZ", "TAPPINGMAXSTIFFNESSYZ"])
def test_dataset_name_is_tolerant(spelling):
    assert dataset_name(spelling) == "tapping_max_stiffness_yz"


def test_every_archive_task_maps_both_ways():
    assert len(ARCHIVE_TASKS) == 7
    for task, name in ARCHIVE_TASKS.items():
        assert dataset_name(task) == name
        assert archive_task_name(name) == task
    assert dataset_name("TapAndHoldMaxStiffnessZFast") == "tap_and_hold_max_stiffness_z_fast"
    assert dataset_name("HoldingStill2") == "holding_still_2"  # generic CamelCase fallback
    assert archive_task_name("holding") is None
