"""The built wheel installs into a clean virtual environment without the extras, offline.

The wheel is built from a copy of the sources (``python -m build --wheel --no-isolation``,
with this environment's setuptools). The clean environment sees this environment's
installed packages through one ``.pth`` folder of links — every distribution except lefo
itself and the extras' Ray, onnx and onnxruntime — so pip resolves lefo's declared
dependencies with ``--no-index`` and ``pip check`` verifies them: a core dependency on an
extra would fail here. Then the installed console script runs from a folder outside the
repository with ``PYTHONPATH`` unset, so the wheel's files are the ones imported.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("build", reason="the wheel test needs the extra lefo[test] (pip install 'lefo[test]')")

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
#: Not linked into the clean environment: lefo itself (the dev install) and the extras' packages.
HIDDEN = ("lefo", "__editable__", "ray", "onnx", "onnxruntime", "pip", "_distutils_hack", "__pycache__")


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None, ok: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    if ok and proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} exited {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return proc


def _hidden(name: str) -> bool:
    base = name.split("-")[0].lower()
    return base in HIDDEN or name.startswith("__editable__") or name.endswith(".pth")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "src", src / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    dist = src / "dist"
    _run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(dist), str(src)], src)
    (whl,) = dist.glob("lefo-*.whl")
    return whl


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("venv")
    env_dir = root / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], root)
    deps = root / "deps"
    deps.mkdir()
    site = Path(sysconfig.get_paths()["purelib"])
    for entry in site.iterdir():
        if not _hidden(entry.name):
            (deps / entry.name).symlink_to(entry)
    py = env_dir / "bin" / "python"
    purelib = _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], root).stdout.strip()
    Path(purelib, "_lefo_test_deps.pth").write_text(f"{deps}\n")
    pip = [sys.executable, "-m", "pip", "--python", str(py), "--disable-pip-version-check"]
    out = _run([*pip, "install", "--no-index", "--find-links", str(wheel.parent), "lefo"], root)
    print(out.stdout[-2000:])  # shown with -s: what the clean install printed
    check = _run([*pip, "check"], root)
    assert "No broken requirements found" in check.stdout
    return env_dir


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    return env


def test_wheel_carries_package_data_and_script(wheel):
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        meta = zf.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
        entry = zf.read(next(n for n in names if n.endswith(".dist-info/entry_points.txt"))).decode()
    shipped = [p.relative_to(ROOT / "src").as_posix() for p in (ROOT / "src/lefo/data").rglob("*") if p.is_file()]
    assert shipped and set(shipped) <= names
    assert "lefo/py.typed" in names and "lefo = lefo.cli:main" in entry
    assert "Requires-Python: >=3.11\n" in meta
    core = [line for line in meta.splitlines() if line.startswith("Requires-Dist:") and "extra ==" not in line]
    assert not any(d.split()[1].split("=")[0] in ("ray", "onnx", "onnxruntime") for d in core), core
    for extra in ("ray", "bench", "test"):
        assert f"Provides-Extra: {extra}" in meta


def test_clean_install_runs_the_commands(venv, tmp_path):
    env, bin_ = _env(), venv / "bin"
    where = _run([str(bin_ / "python"), "-c", "import lefo, importlib.util as u; print(lefo.__file__); "
                  "print(u.find_spec('ray') is None, u.find_spec('onnxruntime') is None)"], tmp_path, env).stdout
    assert where.splitlines() == [str(next(venv.glob("lib/python*/site-packages/lefo/__init__.py"))), "True True"]
    assert "simulate" in _run([str(bin_ / "lefo"), "--help"], tmp_path, env).stdout
    _run([str(bin_ / "lefo"), "simulate", "holding", "--duration", "4", "--out", "sim"], tmp_path, env)
    assert (tmp_path / "sim" / "holding.csv").is_file()
    out = _run([str(bin_ / "lefo"), "conceal", "--trace", "sim/holding.csv", "--methods", "hold,extrapolation",
                "--json"], tmp_path, env).stdout
    assert '"hold"' in out and '"extrapolation"' in out
    ray = _run([str(bin_ / "lefo"), "reproduce", "--backend", "ray", "--quick", "--out", "r"], tmp_path, env, ok=False)
    assert ray.returncode == 2, ray.stderr
    assert "pip install 'lefo[ray]'" in ray.stderr and "Traceback" not in ray.stderr
    assert not (tmp_path / "r").exists()
    fixture = _run([str(bin_ / "python"), "-c", "import importlib.resources as r; "
                    "print((r.files('lefo') / 'data' / 'archive_fixture' / 'README.md').is_file())"], tmp_path, env)
    assert fixture.stdout.strip() == "True"
