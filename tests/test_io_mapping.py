"""Mapping files, resampling and mapped readers: the shipped TU/e recordings and fixtures of our own."""

import gzip
import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lefo.cli import main
from lefo.errors import ConfigError, DataError
from lefo.features import FEATURES
from lefo.io import read_trace, write_trace
from lefo.io.mapped import read_mapped, read_mapped_file, trial_name
from lefo.io.mapping import read_mapping
from lefo.io.resample import resample

TUE = Path(__file__).resolve().parents[1] / "src" / "lefo" / "data" / "tue_1dof"
TUE_MAP = TUE / "mapping.toml"

# A second layout: tab-separated, time in ms, mm and deg, two axes on the operator side, sign flipped.
SECOND = """\
format = "lefo-mapping"
version = 1
lever_arm_m = 0.1

[time]
column = "stamp_ms"
unit = "ms"

[trials]
pattern = "*.tsv*"
condition = '^(?P<condition>[a-z]+)_'

[human]
position_x = { column = "px_mm", unit = "mm" }
position_z = { column = "pz_mm", unit = "mm", sign = -1 }
force_x = { column = "tau_Nm", unit = "N*m", scale = 2.0 }
absent = ["position_y", "velocity_x", "velocity_y", "velocity_z", "force_y", "force_z"]

[robot]
position_x = { column = "angle_deg", unit = "deg" }
absent = ["position_y", "position_z", "velocity_x", "velocity_y", "velocity_z", "force_x", "force_y", "force_z"]
"""


def write_second(folder: Path, name: str, t_ms: np.ndarray, seed: int = 0, compression: str | None = None) -> Path:
    rng = np.random.default_rng(seed)
    n = t_ms.shape[0]
    frame = pd.DataFrame({"stamp_ms": t_ms, "px_mm": 2.0 * t_ms / 1000.0, "pz_mm": np.full(n, 3.0),
                          "tau_Nm": rng.normal(size=n), "angle_deg": np.full(n, 90.0), "unused": np.zeros(n)})
    path = folder / (name + (".tsv.gz" if compression == "gzip" else ".tsv"))
    frame.to_csv(path, sep="\t", index=False, compression=compression)
    return path


@pytest.fixture()
def second(tmp_path):
    m = tmp_path / "second.toml"
    m.write_text(SECOND)
    return m


def test_shipped_recordings_are_read_exactly(tmp_path):
    trace = read_mapped_file(TUE / "m2_question1a_rigid.csv.gz", read_mapping(TUE_MAP))
    raw = pd.read_csv(TUE / "m2_question1a_rigid.csv.gz")  # 2 kHz, 10 000 rows
    n = len(trace)
    assert trace.sample_rate_hz == 1000.0 and n == 5000 and trace.params["resampling"]["source_rate_hz"] == 2000.0
    # positions: every other sample, × the lever arm, bit for bit
    np.testing.assert_array_equal(trace.human[:, 0], 0.075 * raw.x_master_rad.to_numpy()[::2])
    np.testing.assert_array_equal(trace.robot[:, 3], 0.075 * raw.v_slave_filt_rad_s.to_numpy()[::2])
    # force: mean of the two samples of each millisecond (the first has one), N·m / lever arm
    fe = raw.Fe_slave_Nm.to_numpy()
    np.testing.assert_allclose(trace.robot[1:, 6], (fe[1:-1:2] + fe[2::2]) / 2 / 0.075, rtol=0, atol=1e-12)
    assert trace.robot[0, 6] == pytest.approx(fe[0] / 0.075)
    assert trace.params["condition"] == "rigid"
    assert trace.present_mask("human").tolist() == [f in ("position_x", "velocity_x", "force_x") for f in FEATURES]
    assert not trace.human[:, ~trace.present_mask("human")].any()  # absent features are 0


def test_shipped_folder_is_one_dataset_split_per_trial(tmp_path):
    trace = read_mapped(TUE, TUE_MAP)
    segs = trace.params["segments"]
    assert trace.params["trials"] == 8 and len(segs) == 24
    assert {s["condition"] for s in segs} == {"free_motion", "spring", "foam", "rigid"}
    a, b = trace.split_indices()
    assert [a, b] == trace.params["split_rows"]
    assert all(s["stop"] <= a for s in segs if s["part"] == "train")
    assert all(s["start"] >= b for s in segs if s["part"] == "test")
    # each trial's test piece is its last 20 %
    one = read_mapped_file(TUE / "m2_question1b_spring.csv.gz", read_mapping(TUE_MAP))
    seg = next(s for s in segs if s["trial"] == "m2_question1b_spring" and s["part"] == "test")
    np.testing.assert_array_equal(trace.robot[seg["start"]:seg["stop"]], one.robot[one.split_indices()[1]:])
    # preserved through a file and through split
    back = read_trace(write_trace(trace, tmp_path / "d.parquet"))
    assert back.params["segments"] == segs and back.split_indices() == (a, b)
    assert back.present_mask("robot").sum() == 3
    test = back.split()[2]
    assert [s["trial"] for s in test.params["segments"]] == [s["trial"] for s in segs if s["part"] == "test"]
    assert test.params["segments"][0]["start"] == 0 and "split_rows" not in test.params


def test_second_layout_units_signs_and_missing_axes(tmp_path, second):
    t = np.arange(0, 2000, 2.0)  # 500 Hz, ms
    path = write_second(tmp_path, "soft_01", t, compression="gzip")
    trace = read_mapped(path, second)
    assert trial_name(path) == "soft_01" and trace.params["condition"] == "soft"
    assert trace.params["resampling"]["source_rate_hz"] == pytest.approx(500.0)
    assert len(trace) == 1999  # 0 … 1.998 s at 1 kHz
    # a ramp 2 mm/s → 0.002 m/s is linear: interpolation reproduces it exactly
    np.testing.assert_allclose(trace.human[:, 0], 2e-3 * trace.time, atol=1e-15)
    assert np.all(trace.human[:, 2] == -3e-3)  # mm, sign −1
    assert trace.robot[:, 0] == pytest.approx(np.full(len(trace), np.pi / 2 * 0.1))  # deg × lever arm
    assert trace.present_mask("robot").tolist() == [True] + [False] * 8
    raw = pd.read_csv(path, sep="\t")
    tau = raw.tau_Nm.to_numpy()
    # upsampled force by "mean": on a source sample that sample (its period holds one), between them the last
    np.testing.assert_allclose(trace.human[::2, 6], tau * 2.0 / 0.1, rtol=1e-12)
    np.testing.assert_allclose(trace.human[1::2, 6], tau[:999] * 2.0 / 0.1, rtol=1e-12)


def test_irregular_clock_is_handled_and_reported(tmp_path, second):
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.2, 1.8, size=3000))  # ~1 kHz with jitter, ms
    path = write_second(tmp_path, "hard_02", t)
    trace = read_mapped(path, second)
    res = trace.params["resampling"]
    assert res["irregular"] and not res["unchanged"]
    np.testing.assert_allclose(trace.human[:, 0], 2e-3 * (trace.time + t[0] / 1000.0), rtol=1e-9)


def test_resample_a_sinusoid_from_3khz():
    t = np.arange(6000) / 3000.0
    x = np.sin(2 * np.pi * 5.0 * t)[:, None]
    out = resample(t, np.hstack([x, x, x]), ["linear", "hold", "mean"], 1000.0)
    truth = np.sin(2 * np.pi * 5.0 * out.time)
    assert out.source_rate_hz == pytest.approx(3000.0) and not out.irregular
    np.testing.assert_allclose(out.values[:, 0], truth, atol=1e-12)  # on source samples: exact
    # hold and the mean of (t − 1 ms, t] lag by 0 and by 1/3 ms: the derivative bounds their error
    assert np.abs(out.values[:, 1] - truth).max() < 1e-12
    lag = np.sin(2 * np.pi * 5.0 * (out.time[1:] - 1 / 3000.0))
    np.testing.assert_allclose(out.values[1:, 2], lag, atol=2 * np.pi * 5.0 * (1 / 3000.0) ** 2 * 40)


def test_on_grid_recording_is_copied(tmp_path, second):
    path = write_second(tmp_path, "soft_03", np.arange(500.0))  # already 1 kHz
    trace = read_mapped(path, second)
    assert trace.params["resampling"]["unchanged"]
    raw = pd.read_csv(path, sep="\t")
    np.testing.assert_allclose(trace.human[:, 6], raw.tau_Nm.to_numpy() * 2.0 / 0.1, rtol=1e-15, atol=0)


def _bad(tmp_path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("change, words", [
    (('column = "px_mm"', 'column = "px_mn"'), ["human.position_x.column = 'px_mn'", "did you mean 'px_mm'"]),
    (('unit = "ms"', 'unit = "min"'), ["time.unit", "unknown unit 'min'", "use one of s, ms"]),
    (('unit = "mm", sign', 'unit = "inch", sign'), ["human.position_z.unit", "unknown unit 'inch'"]),
    (('position_z = { column', 'position_x = { column'), ["not valid TOML", "a feature mapped twice"]),
    (('absent = ["position_y", "velocity_x"', 'absent = ["position_x", "position_y", "velocity_x"'),
     ["human.position_x", "mapped twice"]),
    (('position_x = { column = "angle_deg", unit = "deg" }\nabsent = ["position_y"',
      'absent = ["position_x", "position_y"'), ["[robot]", "no features", "map at least one"]),
    (('absent = ["position_y", "velocity_x"', 'absent = ["velocity_x"'), ["position_y", "neither mapped nor declared absent"]),
    (('lever_arm_m = 0.1\n', ''), ["human.force_x.unit", "needs the lever arm", "lever_arm_m"]),
    (('[trials]', '[trials]\nregex = "x"'), ["trials.regex", "unknown key"]),
    (('sign = -1', 'sign = 2'), ["human.position_z.sign", "1 or -1"]),
    (('[trials]', '[boundary]\nhuman_force = "sensor"\n[trials]'), ["boundary.human_force", "unknown kind 'sensor'",
                                                                 "displayed, held"]),
    (('[trials]', '[boundary]\nrobot_force = "held"\n[trials]'), ["boundary.robot_force", "unknown key"]),
])
def test_bad_mappings_name_the_key_and_the_fix(tmp_path, change, words):
    old, new = change
    assert old in SECOND
    path = write_second(tmp_path, "soft_01", np.arange(0, 100, 2.0))
    with pytest.raises((ConfigError, DataError)) as err:
        read_mapped(path, _bad(tmp_path, SECOND.replace(old, new)))
    for w in words:
        assert w in str(err.value)


def test_trial_too_short_for_the_window(tmp_path, second):
    folder = tmp_path / "trials"
    folder.mkdir()
    for i, name in enumerate(("soft_a", "hard_b")):
        write_second(folder, name, np.arange(0, 80, 1.0), seed=i)  # 80 ms: a 16-row test part
    assert len(read_mapped(folder, second, window=5)) == 160
    with pytest.raises(DataError, match=r"trial 'hard_b': its validation part has 8 samples at 1000 Hz, too short "
                                        r"for a window of 10 .* split.mode = 'trials'"):
        read_mapped(folder, second, window=10)


def test_condition_pattern_must_match(tmp_path, second):
    path = write_second(tmp_path, "SOFT01", np.arange(0, 100, 1.0))
    with pytest.raises(ConfigError, match="trials.condition .* does not match the file name 'SOFT01.tsv'"):
        read_mapped(path, second)


@pytest.mark.skipif(importlib.util.find_spec("zstandard") is not None, reason="zstandard is installed")
def test_zst_without_the_library_says_so(tmp_path, second):
    path = tmp_path / "soft_01.tsv.zst"
    path.write_bytes(b"\x28\xb5\x2f\xfd" + b"\0" * 16)
    with pytest.raises(DataError, match="need the zstandard package"):
        read_mapped(path, second)


def test_corrupt_gzip_is_a_clear_error(tmp_path, second):
    path = tmp_path / "soft_01.tsv.gz"
    path.write_bytes(gzip.compress(b"stamp_ms\tpx_mm\n0\t1\n")[:-9])
    with pytest.raises(DataError, match="soft_01.tsv.gz"):
        read_mapped(path, second)


def test_cli_info_and_convert_with_map(tmp_path, capsys):
    assert main(["info", str(TUE), "--map", str(TUE_MAP)]) == 0
    out = capsys.readouterr().out
    assert "original rate   2000 Hz -> 1000 Hz" in out and "absent (robot) position_y" in out
    assert "condition       rigid: 2 trial(s)" in out and "position_y (m)         absent" in out
    dest = tmp_path / "tue.csv"
    assert main(["convert", str(TUE / "m2_question1b_foam.csv.gz"), str(dest), "--map", str(TUE_MAP)]) == 0
    assert read_trace(dest).params["present"]["human"] == ["position_x", "velocity_x", "force_x"]
    capsys.readouterr()
    bad = _bad(tmp_path, TUE_MAP.read_text().replace('"x_master_rad"', '"x_master"'))
    assert main(["info", str(TUE), "--map", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "human.position_x.column = 'x_master' is not a column" in err and "Traceback" not in err


def test_reproduce_reads_one_dataset_per_condition(tmp_path):
    from types import SimpleNamespace

    from lefo.reproduce.cells import dataset_cell
    from lefo.reproduce.sources import data_sources

    sources, notes = data_sources(TUE, TUE_MAP)
    assert sorted(sources) == ["foam", "free_motion", "rigid", "spring"]
    assert "one dataset per condition (chronological split)" in notes[0] and "rigid: 2 trial(s)" in notes[0]
    out = dataset_cell(sources["rigid"], {}, SimpleNamespace(workdir=tmp_path))
    trace = read_trace(tmp_path / "trace.parquet")
    assert out["name"] == "rigid" and out["split"] == trace.params["split_rows"]
    assert {s["trial"] for s in trace.params["segments"]} == {"m2_question1a_rigid", "m2_question1b_rigid"}
    assert trace.present_mask("human").sum() == 3
    with pytest.raises(ConfigError, match="--map .*no such file"):
        data_sources(TUE, tmp_path / "missing.toml")


def test_conceal_reads_a_recording_through_the_mapping(capsys):
    assert main(["conceal", "--trace", str(TUE / "m2_question1a_spring.csv.gz"), "--map", str(TUE_MAP),
                 "--methods", "hold", "--loss", "0.1", "--burst", "5"]) == 0
    out = capsys.readouterr().out
    assert "| human | hold |" in out and "| robot | hold |" in out and "m2_question1a_spring" in out


def test_boundary_human_force_reaches_the_trace(tmp_path, second):
    """``[boundary] human_force`` is read into the trace (default "displayed"), and a replay reads it."""
    from lefo.conceal.replay import DEFAULT_BOUNDARY, Boundary

    path = write_second(tmp_path, "soft_01", np.arange(0, 100, 1.0))
    assert read_mapped(path, second).params["human_force"] == "displayed"
    held = read_mapped(path, _bad(tmp_path, SECOND.replace("[trials]", '[boundary]\nhuman_force = "held"\n[trials]')))
    assert held.params["human_force"] == "held"
    assert not DEFAULT_BOUNDARY.displayed(held) and Boundary(human_force="displayed").displayed(held)
    with pytest.raises(ConfigError, match="Boundary.human_force must be one of displayed, held"):
        Boundary(human_force="sensor")
