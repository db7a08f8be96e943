"""Optional extras: a missing Ray or onnxruntime is answered with the ``pip install`` to run.

The module is made unimportable by setting ``sys.modules[name] = None`` (Python then raises
ImportError on ``import name``), so these tests run whether or not the extra is installed.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

import pytest

from lefo import _optional
from lefo.cli import main
from lefo.errors import LefoError, MissingExtraError
from lefo.reproduce import run_grid

ROOT = Path(__file__).resolve().parents[1]


def _hide(monkeypatch, *modules):
    for name in modules:
        for loaded in [m for m in sys.modules if m == name or m.startswith(name + ".")]:
            monkeypatch.delitem(sys.modules, loaded)
        monkeypatch.setitem(sys.modules, name, None)


def test_extras_match_pyproject():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    for extra, modules in _optional.EXTRAS.items():
        # distribution names and import names coincide for these packages
        assert sorted(extras[extra]) == sorted(modules)
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    names = {re.split(r"[<>=!~\[ ]", d)[0] for d in deps}
    assert not names & {"ray", "onnx", "onnxruntime"}, "heavy optional packages must stay out of the core install"


def test_require_names_the_extra(monkeypatch):
    _hide(monkeypatch, "ray")
    with pytest.raises(MissingExtraError, match=re.escape("pip install 'lefo[ray]'")) as info:
        _optional.require("ray", "the Ray backend")
    assert isinstance(info.value, LefoError) and isinstance(info.value, ImportError)
    assert "the Ray backend" in str(info.value) and "'ray'" in str(info.value)


def test_require_returns_the_module(monkeypatch):
    import json

    monkeypatch.setitem(_optional.EXTRAS, "fake", ("json",))
    assert _optional.require("json", "x") is json
    _optional.require_extra("fake", "x")  # every module present: no error
    with pytest.raises(KeyError, match="no extra"):
        _optional.require_extra("nope", "x")
    with pytest.raises(KeyError, match="belongs to no extra"):
        _optional.require("numpy", "x")


def test_run_grid_ray_backend_without_ray(monkeypatch, tmp_path):
    _hide(monkeypatch, "ray")
    with pytest.raises(MissingExtraError, match=re.escape("pip install 'lefo[ray]'")):
        run_grid([], tmp_path / "out", backend="ray", progress=False)
    assert not (tmp_path / "out").exists()  # failed before writing anything


def test_reproduce_cli_ray_without_ray(monkeypatch, tmp_path, capsys):
    _hide(monkeypatch, "ray")
    assert main(["reproduce", "--backend", "ray", "--quick", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "lefo reproduce: error:" in err and "pip install 'lefo[ray]'" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_bench_without_onnxruntime(monkeypatch, capsys):
    _hide(monkeypatch, "onnxruntime")
    assert main(["bench", "--repeats", "10"]) == 2
    err = capsys.readouterr().err
    assert "lefo bench: error:" in err and "pip install 'lefo[bench]'" in err and "onnxruntime" in err
