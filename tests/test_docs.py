"""docs/api.md runs: its ```python blocks in order in one namespace, its ```console
``$ lefo …`` lines through the command's own entry point, in a fresh folder."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import pytest

from lefo.cli import main

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"
BLOCK = re.compile(r"^```(python|console)\n(.*?)^```", re.S | re.M)


def _blocks() -> list[tuple[str, str]]:
    return [(m.group(1), m.group(2)) for m in BLOCK.finditer(DOC.read_text())]


def test_the_doc_has_code():
    kinds = [k for k, _ in _blocks()]
    assert kinds.count("python") >= 3 and "console" in kinds


@pytest.mark.slow
def test_api_md_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "api_md"}
    for i, (kind, code) in enumerate(_blocks()):
        if kind == "python":
            exec(compile(code, f"{DOC.name}[block {i}]", "exec"), namespace)
            continue
        for line in code.splitlines():
            if line.startswith("$ lefo "):
                assert main(shlex.split(line)[2:]) == 0, line
    for figure in ("conceal.png", "scores.png", "closed-loop.png"):
        assert (tmp_path / figure).stat().st_size > 0
    assert {"hold", "extrapolation", "kalman", "var"} <= set(namespace["best"].index)
    assert namespace["ahead"].shape == (6000, 9) and namespace["next_rows"].shape == (6000 - 10, 9)
    assert namespace["loop"].mode == "closed-loop" and namespace["run"].mode == "replay"
