"""The report, built from a small but real run of the reproduce grid (every cell kind, tiny sizes).

``small_report(out)`` runs the real pipeline on two short simulated datasets with tiny
networks and short trainings, writes the report, and is shared with the browser test
(built once per session, copied where each test wants it).
"""

from __future__ import annotations

import base64
import csv
import json
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from lefo.features import FEATURES
from lefo.reproduce.assemble import accuracy_rows, assemble, machine_info
from lefo.reproduce.plan import Settings, build_plan
from lefo.reproduce.published import TABLE1_MS
from lefo.reproduce.report import write_report
from lefo.reproduce.runner import run_grid
from lefo.reproduce.sources import simulated_sources

PAPER = Path("/work/shared/paper/lefo-mlsp2025.tex")
DATASETS = ("drag_max_stiffness_y", "tapping_max_stiffness_z")
_BUILT: dict[str, Path] = {}


def tiny_settings() -> Settings:
    sweep = ({"name": "plain", "dropout": 0.0, "lr": 0.01, "lr_decay": 1.0, "batch_size": 32, "epochs": 1},
             {"name": "dropout, decay", "dropout": 0.1, "lr": 0.01, "lr_decay": 0.7, "batch_size": 16, "epochs": 1})
    return Settings(
        runs=2, quick=True, datasets=DATASETS, duration_s=3.0,
        train={"max_iterations": 1, "max_steps_per_epoch": 4, "eval_samples": 300, "human_depth": 2,
               "robot_depth": 2, "width": 16},
        methods=("lefo", "mse", "hold", "extrapolation"), bound={"segment": 120, "steps": 2, "steps_fig3": 3, "updates": 2},
        sweep=sweep, sweep_segment=120, conceal_losses=(0.1, 0.2), conceal_bursts=(1.0, 5.0),
        conceal_methods=("lefo", "hold", "extrapolation"), inference_repeats=300,
    )


def small_report(out: Path) -> Path:
    """Run the tiny grid and write its report to ``out`` (the first call computes, later ones copy)."""
    if "report" not in _BUILT:
        root = Path(tempfile.mkdtemp(prefix="lefo-small-report-"))
        s = tiny_settings()
        plan = build_plan(s, simulated_sources(s.datasets, s.seed, s.duration_s))
        run = run_grid(plan.cells(), root, jobs=1, progress=False)
        assert run.ok, run.failed
        data = assemble(plan, run, command="lefo reproduce (tiny test grid)", wall_s=run.wall_s,
                        machine=machine_info(1, "local"))
        write_report(data, root)
        _BUILT["report"] = root
    shutil.copytree(_BUILT["report"], out, ignore=shutil.ignore_patterns("cache", ".lock"))
    return out


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    return small_report(tmp_path_factory.mktemp("report") / "out")


def test_every_file_and_figure_is_written(report):
    for name in ("report.html", "report.md", "results.csv", "results.json", "reproduce.log"):
        assert (report / name).is_file(), name
    figs = sorted(p.name for p in (report / "figures").glob("*.png"))
    assert figs == ["conceal_stretch.png", "conceal_sweep.png", "fig2_accuracy.png", "fig3_bound.png",
                    "fig4_parameter_space.png"]
    html = (report / "report.html").read_text()
    uris = re.findall(r'src="data:image/png;base64,([^"]+)"', html)
    assert len(uris) == 5
    assert all(base64.b64decode(u)[:8] == b"\x89PNG\r\n\x1a\n" for u in uris)
    assert not re.search(r'(src|href)="(?!data:|#)', html)  # nothing outside the page
    md = (report / "report.md").read_text()
    for fig in figs:
        assert f"(figures/{fig})" in md


def test_hold_baseline_matches_an_independent_computation(report):
    """The hold row of the report is 1 − |s[t−1] − s[t]| / max|s| over the test part, by hand."""
    import lefo

    data = json.loads((report / "results.json").read_text())
    trace = lefo.simulate(DATASETS[0], seed=0, duration=3.0)
    _, b = trace.split_indices()
    for side, target in (("human", trace.robot), ("robot", trace.human)):
        true, prev = target[b:], target[b - 1:-1]
        scale = np.abs(true).max(axis=0)
        err = np.abs(prev - true)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(scale > 0, err / scale, np.where(err == 0, 0.0, np.inf))
        expected = np.clip(1 - ratio, 0, 1).mean(axis=0)
        got = {r["feature"]: r["mean"] for r in data["accuracy"] if r["dataset"] == DATASETS[0]
               and r["side"] == side and r["method"] == "hold" and r["metric"] == "accuracy"}
        constant = np.ptp(true, axis=0) == 0  # not scored: listed, None, in no mean
        assert [got[f] is None for f in FEATURES] == constant.tolist()
        np.testing.assert_allclose([got[f] for f, c in zip(FEATURES, constant) if not c], expected[~constant],
                                   rtol=1e-12, atol=1e-12)


def test_tables_mark_the_best_and_agree_with_the_data(report):
    data = json.loads((report / "results.json").read_text())
    md = (report / "report.md").read_text()
    block = md.split("**LeFo accuracy (%): LeFo against the baselines**")[1].split("\n\n")[1]
    lines = [ln for ln in block.splitlines() if ln.startswith("| Drag") or ln.startswith("| Tapping")]
    assert len(lines) == 4  # two datasets × two sides
    for line in lines:
        cells = [c.strip() for c in line.strip("|").split("|")]
        vals = [float(c.strip("*").split("±")[0]) for c in cells[2:]]
        bold = [i for i, c in enumerate(cells[2:]) if c.startswith("**")]
        assert bold and all(vals[i] == max(vals) for i in bold)  # the best (ties all marked)
    # the per-row mean in the table is the mean over features of the run means in results.json
    ds, side = DATASETS[0], "human"
    rows = [r for r in data["accuracy"] if (r["dataset"], r["side"], r["method"], r["metric"]) ==
            (ds, side, "lefo", "accuracy")]
    assert len(rows) == 9 and all(r["n"] == (0 if r["mean"] is None else 2) for r in rows)
    want = f"{100 * np.mean([r['mean'] for r in rows if r['mean'] is not None]):.2f}"  # the scored features
    first = next(ln for ln in lines if ln.startswith("| Drag") and "| human |" in ln)
    assert want in first


def test_csv_holds_the_json_numbers(report):
    data = json.loads((report / "results.json").read_text())
    with open(report / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    acc = [r for r in rows if r["table"] == "accuracy"]
    assert len(acc) == len(data["accuracy"])
    by_key = {(r["dataset"], r["side"], r["method"], r["feature"], r["metric"]): r for r in data["accuracy"]}
    for r in acc[:50]:
        ref = by_key[(r["dataset"], r["side"], r["method"], r["feature"], r["metric"])]
        if ref["mean"] is not None:
            assert float(r["mean"]) == pytest.approx(ref["mean"], rel=1e-12)
    assert {r["table"] for r in rows} >= {"accuracy", "inference", "bound", "bound_sweep", "conceal"}


def test_report_sections_have_real_content(report):
    data = json.loads((report / "results.json").read_text())
    assert {r["method"] for r in data["accuracy"]} == {"lefo", "mse", "hold", "extrapolation"}
    assert {(r["dataset"], r["side"], r["path"]) for r in data["inference"]} >= {
        (d, s, p) for d in DATASETS for s in ("human", "robot") for p in ("lean", "torch")}
    assert all(r["median_us"] > 0 for r in data["inference"])
    ver = data["bound"]["verification"]
    assert set(ver) == set(DATASETS) and len(ver[DATASETS[0]]["steps"]) == 3
    for v in ver.values():
        held = np.mean([s["L"] <= s["bound"] for s in v["steps"]])
        assert v["fraction_held"] == pytest.approx(held)
    assert [p["setting"] for p in data["bound"]["sweep"]] == ["plain", "dropout, decay"]
    conceal = data["conceal"]
    assert len(conceal) == 2 * 2 * 2 * 2 * 3  # datasets × losses × bursts × sides × methods
    st = data["stretch"]
    assert st["dataset"] == DATASETS[0] and any(st["lost"]) and set(st["methods"]) == {"lefo", "hold", "extrapolation"}
    # where a sample arrived, every method used the true value
    truth, lost = np.asarray(st["truth"]), np.asarray(st["lost"])
    for vals in st["methods"].values():
        np.testing.assert_allclose(np.asarray(vals)[~lost], truth[~lost])


def test_best_marks_ties_and_not_all_equal_rows():
    from lefo.reproduce.tables import best_of

    assert best_of([0.5, 0.9, None, 0.9]) == [1, 3]
    assert best_of([3.0, 1.0, 2.0], higher=False) == [1]
    assert best_of([0.0, 0.0, 0.0], higher=False) == []  # nothing to mark when every method ties
    assert best_of([None, None]) == [] and best_of([0.7]) == [0]


def test_accuracy_rows_aggregate_runs():
    vals = np.arange(18, dtype=float).reshape(2, 9) / 20
    items = [({"dataset": "d", "method": "m"}, {"metrics": {"human": {"accuracy": list(v)}}}) for v in vals]
    rows = accuracy_rows(items)
    assert len(rows) == 9
    for r in rows:
        j = FEATURES.index(r["feature"])
        assert r["mean"] == pytest.approx(vals[:, j].mean())
        assert r["std"] == pytest.approx(vals[:, j].std(ddof=1)) and r["n"] == 2


def test_write_report_on_empty_results(tmp_path):
    paths = write_report({"summary": {"datasets": [], "command": "x"}}, tmp_path)
    assert "Summary" in paths["html"].read_text()
    assert not list((tmp_path / "figures").glob("*.png")) if (tmp_path / "figures").exists() else True


@pytest.mark.skipif(not PAPER.is_file(), reason="the paper's source is not on this machine")
def test_table1_is_copied_exactly_from_the_paper():
    tex = PAPER.read_text()
    body = tex.split(r"\label{tab: inference_times}")[1].split(r"\end{tabular}")[0]
    found = {}
    for line in body.splitlines():
        m = re.match(r"\s*&([A-Za-z][^&]*?)\s*&\s*([\d.\s&]+)\\\\", line)
        if m and "Features" not in m.group(1):
            found[m.group(1).strip()] = tuple(float(x) for x in m.group(2).split("&"))
    from lefo.reproduce.published import DATASET_TITLES

    assert len(found) == 7
    for ds, title in DATASET_TITLES.items():
        assert TABLE1_MS[ds] == found[title]
