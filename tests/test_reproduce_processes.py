"""Processes and outputs: reproduce's workers die with their parent (SIGTERM or SIGKILL), bad
--out folders and oversized sizes are clear errors, a failed train leaves no partial --out."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from lefo.cli import main
from lefo.errors import ConfigError
from lefo.io import write_trace
from lefo.reproduce import run_grid
from lefo.reproduce.plan import quick_settings
from lefo.trace import Trace

TESTS = Path(__file__).resolve().parent


def sleep_cell(params, inputs, ctx):
    """Writes its worker's pid, then sleeps far longer than the test waits."""
    Path(params["dir"], f"{os.getpid()}.pid").write_text("")
    time.sleep(120)
    return {}


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")  # a zombie has ended (its reaper may be slow in a container)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_workers_die_with_their_parent(tmp_path, sig):
    pids = tmp_path / "pids"
    pids.mkdir()
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(TESTS)!r})
        from lefo.reproduce import Cell, Kind, run_grid
        kind = Kind("sleep", "test_reproduce_processes:sleep_cell", cost_s=1.0)
        cells = [Cell(kind, {{"i": i, "dir": {str(pids)!r}}}) for i in range(2)]
        run_grid(cells, {str(tmp_path / "out")!r}, jobs=2, progress=False)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(list(pids.iterdir())) < 2 and proc.poll() is None:
            time.sleep(0.2)
        workers = [int(p.stem) for p in pids.iterdir()]
        assert len(workers) == 2 and all(_alive(w) for w in workers), (workers, proc.poll())
        proc.send_signal(sig)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "workers outlived their parent"
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
        for w in [int(p.stem) for p in pids.iterdir()]:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    if sig == signal.SIGTERM:  # stopped cleanly: the lock is free, nothing half-written is kept
        assert run_grid([], tmp_path / "out", progress=False).ok
        assert not list((tmp_path / "out" / "cache" / "sleep").glob("[!.]*"))


def test_out_that_is_a_file_or_cannot_be_made(tmp_path, capsys):
    file = tmp_path / "results.txt"
    file.write_text("not a folder")
    for out, message in ((file, "is a file, not a folder"), (file / "sub", "is a file, so the folder cannot be made")):
        with pytest.raises(ConfigError, match=message):
            run_grid([], out, progress=False)
        assert main(["reproduce", "--quick", "--datasets", "free_air", "--out", str(out), "--dry-run"]) == 2
        assert message in capsys.readouterr().err
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if not os.access(ro, os.W_OK):  # (root may write anywhere)
            with pytest.raises(ConfigError, match="not writable"):
                run_grid([], ro / "x", progress=False)
    finally:
        ro.chmod(0o700)


def test_sizes_have_upper_bounds(tmp_path, capsys):
    for argv in (["reproduce", "--runs", "1000000000", "--dry-run", "--out", str(tmp_path)],
                 ["reproduce", "--jobs", "0", "--dry-run", "--out", str(tmp_path)],
                 ["train", "--dataset", "free_air", "--runs", "5000"],
                 ["train", "--dataset", "free_air", "--window", "100000"],
                 ["bench", "--repeats", "100000000000"],
                 ["simulate", "free_air", "--duration", "1e12", "--out", str(tmp_path / "x.csv")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "must be in [" in err or "must be in (" in err, (argv, err)
    with pytest.raises(ConfigError, match=r"--runs must be an integer in \[1, 1000\]"):
        quick_settings(runs=10**9)


def test_a_failed_train_leaves_no_partial_out(tmp_path, capsys):
    rng = np.random.default_rng(0)
    short = Trace(np.arange(15) / 1000.0, rng.normal(size=(15, 9)) * 1e-3, rng.normal(size=(15, 9)) * 1e-3,
                  name="short")
    path = write_trace(short, tmp_path / "short.csv")
    out = tmp_path / "runs"
    assert main(["train", "--trace", str(path), "--tiny", "--out", str(out)]) == 2
    assert "short" in capsys.readouterr().err
    assert not out.exists()
    out.write_text("x")
    assert main(["train", "--trace", str(path), "--tiny", "--out", str(out)]) == 2
    assert "is a file" in capsys.readouterr().err and out.read_text() == "x"
