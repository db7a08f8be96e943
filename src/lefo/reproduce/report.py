"""The report of a reproduce run: ``report.html``, ``report.md``, ``results.csv``, ``results.json``.

``report.html`` is one self-contained page: inline CSS, figures embedded as base64 PNG data
URIs, no script and no external resource, so it opens anywhere without a network.
``report.md`` has the same tables and links the figures written to ``figures/``.

The report data (also ``results.json``) is a dict:

- ``summary``: ``command``, ``wall_s``, ``machine`` (dict), ``data_source``, ``datasets``,
  ``runs``, ``quick``, ``cells`` (``total``, ``computed``, ``cached``, ``failed``), ``created``,
  ``notes`` (list of str);
- ``accuracy``: rows ``{dataset, side, method, feature, metric, mean, std, n}``, ``metric`` one
  of ``accuracy`` (the LeFo accuracy), ``range_accuracy``, ``nrmse_accuracy``, ``rmse`` (physical units);
- ``inference``: rows ``{dataset, side, path, median_us, p99_us}``;
- ``bound``: ``{"dataset": name, "verification": {dataset: {side, steps: [{L, second_order,
  bound, first_order}], fraction_held, why}}, "sweep": [{setting, lambda_max, dtheta_sq, L,
  bound, held}]}``;
- ``conceal``: the concealment sweep's JSON (:func:`lefo.conceal.sweep_tables.to_json`, every
  dataset's cell merged; ``mode`` closed-loop or replay), or None.
"""

from __future__ import annotations

import base64
import csv
import html
import io
from pathlib import Path
from typing import Any

from .. import _files
from ..features import GROUPS
from ..metrics import REPORTED, TABLE
from . import figures, tables
from .conceal_section import CONCEAL_FIGURES, conceal_csv_rows, conceal_figures, conceal_items
from .tables import Table

__all__ = ["write_report", "render_html", "render_markdown", "results_csv", "FIGURES"]

#: figure file name -> (heading, caption)
FIGURES = {
    "fig2_accuracy.png": "Fig. 2: LeFo accuracy ± std per feature, human side beside robot side, per dataset "
                         "(mean over runs, chronological test part).",
    "fig3_bound.png": "Fig. 3: the bound of Eq. 23 checked at every online update step: the actual loss change L, "
                      "its second-order estimate, the bound ½ λ_max ‖Δθ‖², and the first-order term the bound "
                      "assumes is near zero.",
    "fig4_parameter_space.png": "Fig. 4: parameter space: λ_max against ‖Δθ‖² for trainings under different "
                                "settings (dropout, learning-rate decay, initial learning rate, batch size), "
                                "coloured by the measured L.",
    **CONCEAL_FIGURES,
}

CSS = """
body{font-family:-apple-system,"Segoe UI",Roboto,"Helvetica Neue",Arial,sans-serif;color:#1d2733;
background:#f6f7f9;margin:0;line-height:1.45}
main{max-width:1180px;margin:0 auto;padding:24px 28px 60px;background:#fff;box-shadow:0 0 12px #0001}
h1{font-size:1.7em;margin:.2em 0 .1em}h2{font-size:1.3em;margin-top:2em;border-bottom:2px solid #1f5fa8;
padding-bottom:.2em}h3{font-size:1.05em;margin-top:1.4em;color:#1f3f66}
.lede{color:#4a5866;margin-top:0}
table{border-collapse:collapse;margin:.6em 0 .3em;font-size:.82em;font-variant-numeric:tabular-nums}
th,td{padding:3px 8px;border-bottom:1px solid #e1e5ea;text-align:right;white-space:nowrap}
th{background:#eef2f7;color:#1f3f66;font-weight:600;position:sticky;top:0}
td:first-child,th:first-child,td.l{text-align:left}tr:nth-child(even) td{background:#fafbfc}
td.best{font-weight:700;color:#0b3d7a;background:#e4eefb!important}
.scroll{overflow-x:auto;max-width:100%}
.note{font-size:.8em;color:#5a6673;margin:.1em 0 1em}
figure{margin:1em 0 1.6em}figure img{max-width:100%;height:auto;border:1px solid #e1e5ea}
figcaption{font-size:.85em;color:#3d4957;margin-top:.3em}
code{background:#eef2f7;padding:1px 4px;border-radius:3px;font-size:.92em}
.warn{background:#fff6e0;border-left:4px solid #e0a100;padding:6px 12px;font-size:.9em}
nav a{margin-right:12px;font-size:.9em}
"""


def _figures(data: dict[str, Any]) -> dict[str, bytes]:
    s = data.get("summary", {})
    datasets = list(s.get("datasets", []))
    bound = data.get("bound", {}) or {}
    made = {
        "fig2_accuracy.png": figures.fig2_accuracy(data.get("accuracy", []), datasets),
        "fig3_bound.png": figures.fig3_bound(bound.get("verification", {}), bound.get("dataset", "")),
        "fig4_parameter_space.png": figures.fig4_parameter_space(bound.get("sweep", [])),
        **conceal_figures(data.get("conceal")),
    }
    return {k: v for k, v in made.items() if v is not None}


def _sections(data: dict[str, Any]) -> list[tuple[str, list[Any]]]:
    """(heading, [Table | figure-name | paragraph str]) in page order."""
    s = data.get("summary", {})
    datasets = list(s.get("datasets", []))
    acc = data.get("accuracy", [])
    inf = data.get("inference", [])
    bound = data.get("bound", {}) or {}
    conceal = data.get("conceal")
    sections: list[tuple[str, list[Any]]] = []
    sections.append(("Fig. 2: prediction accuracy per dataset and feature",
                     ["fig2_accuracy.png", *tables.fig2_tables(acc, datasets)]))
    sections.append(("Table 1: inference time", [tables.table1(inf, datasets), tables.inference_detail(inf, datasets)]))
    b = [tables.bound_table(bound.get("verification", {}), datasets), "fig3_bound.png",
         "fig4_parameter_space.png", tables.sweep_table(bound.get("sweep", []))]
    sections.append(("Fig. 3 and Fig. 4: the Taylor-expansion bound", b))
    comp: list[Any] = [tables.comparison_table(acc, datasets, m) for m in REPORTED if TABLE[m].percent]
    comp.append(tables.comparison_table(acc, datasets, "rmse", GROUPS["force"]))
    sections.append(("LeFo against the baselines and the MSE ablation", comp))
    mode = (conceal or {}).get("mode")
    sections.append((f"Loss concealment ({mode})" if mode else "Loss concealment", conceal_items(conceal)))
    sections.append(("Published numbers beside ours", [tables.published_table(acc, inf, s.get("constant_features"),
                                                                   s.get("data_source", "").startswith("simulated")), tables.later_work_table()]))
    return [(h, [x for x in items if x is not None]) for h, items in sections]


def _summary_rows(data: dict[str, Any]) -> list[tuple[str, str]]:
    s = data.get("summary", {})
    m = s.get("machine", {})
    cells = s.get("cells", {})
    wall = s.get("wall_s")
    return [
        ("command", s.get("command", "")),
        ("data", s.get("data_source", "")),
        ("datasets", ", ".join(figures.title(d) for d in s.get("datasets", []))),
        ("runs per method", str(s.get("runs", ""))),
        ("mode", "quick (short trainings)" if s.get("quick") else "full"),
        ("wall-clock time", "–" if wall is None else f"{wall:.1f} s ({wall / 60:.1f} min)"),
        ("cells", f"{cells.get('total', 0)} in all: {cells.get('computed', 0)} computed in this run, "
                  f"{cells.get('cached', 0)} from the cache, {cells.get('failed', 0)} failed; "
                  f"{cells.get('compute_s', 0.0) / 60:.1f} min of compute summed over cells (one thread each)"),
        ("machine", ", ".join(f"{k} {v}" for k, v in m.items())),
        ("created", s.get("created", "")),
    ]


# --- HTML ------------------------------------------------------------------------------------
def _html_table(t: Table) -> str:
    e = html.escape
    head = "".join(f"<th>{e(h)}</th>" for h in t.header)
    body = []
    for i, row in enumerate(t.rows):
        tds = "".join(f'<td class="{"best" if (i, j) in t.bold else ("l" if j < 2 and not c[:1].isdigit() else "")}">'
                      f"{e(c)}</td>" for j, c in enumerate(row))
        body.append(f"<tr>{tds}</tr>")
    note = f'<p class="note">{e(t.note)}</p>' if t.note else ""
    return (f"<h3>{e(t.title)}</h3><div class=\"scroll\"><table><thead><tr>{head}</tr></thead>"
            f"<tbody>{''.join(body)}</tbody></table></div>{note}")


def render_html(data: dict[str, Any], figs: dict[str, bytes]) -> str:
    e = html.escape
    s = data.get("summary", {})
    cmd = s.get("command", "lefo reproduce")
    parts = ["<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">",
             "<meta name=\"viewport\" content=\"width=device-width,initial-scale=1\">",
             "<title>lefo reproduce: report</title>",
             f"<style>{CSS}</style></head><body><main>",
             "<h1>LeFo reproduced: leader-follower haptic signal prediction</h1>",
             "<p class=\"lede\">The experiments of <em>Signal Prediction for Loss Mitigation in Tactile Internet: "
             "A Leader-Follower Game-Theoretic Approach</em> (MLSP 2025), end to end.</p>"]
    secs = _sections(data)
    parts.append("<nav>" + "".join(f'<a href="#s{i}">{e(h.split(":")[0])}</a>' for i, (h, _) in enumerate(secs, 1))
                 + "</nav>")
    parts.append("<h2 id=\"s0\">Summary</h2><table>" + "".join(
        f"<tr><td class=\"l\"><b>{e(k)}</b></td><td class=\"l\" style=\"white-space:normal\">{e(v)}</td></tr>"
        for k, v in _summary_rows(data)) + "</table>")
    if s.get("data_source", "").startswith("simulated"):
        parts.append("<p class=\"warn\">These traces are lefo's physics simulation of the paper's scenarios, not the "
                     "authors' recordings: the paper's own numbers appear beside ours only as the bar.</p>")
    for note in s.get("notes", []):
        parts.append(f"<p class=\"note\">{e(note)}</p>")
    for i, (heading, items) in enumerate(secs, 1):
        parts.append(f"<h2 id=\"s{i}\">{e(heading)}</h2>")
        for item in items:
            if isinstance(item, Table):
                parts.append(_html_table(item))
            elif item in figs:
                uri = "data:image/png;base64," + base64.b64encode(figs[item]).decode("ascii")
                parts.append(f"<figure><img src=\"{uri}\" alt=\"{e(FIGURES[item])}\"><figcaption>"
                             f"{e(FIGURES[item])} Made by <code>{e(cmd)}</code>.</figcaption></figure>")
    parts.append("<p class=\"note\">Every number here is also in <code>results.csv</code> and "
                 "<code>results.json</code> beside this page.</p></main></body></html>")
    return "\n".join(parts)


# --- Markdown --------------------------------------------------------------------------------
def _md_table(t: Table) -> str:
    def cell(i: int, j: int, c: str) -> str:
        c = c.replace("|", "\\|")
        return f"**{c}**" if (i, j) in t.bold else c

    lines = [f"**{t.title}**", "", "| " + " | ".join(t.header) + " |",
             "|" + "|".join(" --- " if j < 2 else " ---: " for j in range(len(t.header))) + "|"]
    lines += ["| " + " | ".join(cell(i, j, c) for j, c in enumerate(row)) + " |" for i, row in enumerate(t.rows)]
    if t.note:
        lines += ["", f"*{t.note}*"]
    return "\n".join(lines) + "\n"


def render_markdown(data: dict[str, Any], figs: dict[str, bytes]) -> str:
    cmd = data.get("summary", {}).get("command", "lefo reproduce")
    out = ["# LeFo reproduced: report", "", "| | |", "| --- | --- |"]
    out += [f"| {k} | {v.replace('|', '/')} |" for k, v in _summary_rows(data)]
    out.append("")
    for heading, items in _sections(data):
        out += [f"## {heading}", ""]
        for item in items:
            if isinstance(item, Table):
                out.append(_md_table(item))
            elif item in figs:
                out += [f"![{FIGURES[item]}](figures/{item})", "", f"*{FIGURES[item]} Made by `{cmd}`.*", ""]
    return "\n".join(out) + "\n"


# --- CSV / JSON ------------------------------------------------------------------------------
CSV_COLUMNS = ["table", "dataset", "side", "method", "feature", "metric", "setting", "mean", "std", "n"]


def results_csv(data: dict[str, Any]) -> str:
    """Every number as one long table (one value per line) for people who plot their own."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in data.get("accuracy", []):
        w.writerow({"table": "accuracy", **{k: r.get(k) for k in CSV_COLUMNS if k in r}})
    for r in data.get("inference", []):
        for stat in ("median_us", "p99_us"):
            w.writerow({"table": "inference", "dataset": r["dataset"], "side": r["side"], "method": r.get("path"),
                        "feature": "all", "metric": stat, "mean": r[stat], "n": r.get("n")})
    bound = data.get("bound", {}) or {}
    for ds, v in bound.get("verification", {}).items():
        w.writerow({"table": "bound", "dataset": ds, "side": v.get("side"), "metric": "fraction_held",
                    "mean": v.get("fraction_held"), "n": len(v.get("steps", []))})
    for p in bound.get("sweep", []):
        for k in ("lambda_max", "dtheta_sq", "L", "bound"):
            w.writerow({"table": "bound_sweep", "dataset": bound.get("dataset"), "setting": p.get("setting"),
                        "metric": k, "mean": p.get(k)})
    for row in conceal_csv_rows(data.get("conceal")):
        w.writerow(row)
    return buf.getvalue()


def write_report(data: dict[str, Any], out: str | Path) -> dict[str, Path]:
    """Write the four report files and ``figures/*.png`` under ``out``; returns their paths."""
    out = Path(out)
    data = _files.jsonable(data)
    figs = _figures(data)
    for name, png in figs.items():
        _files.write_bytes(out / "figures" / name, png, parents=True)
    paths = {"html": out / "report.html", "md": out / "report.md", "csv": out / "results.csv",
             "json": out / "results.json"}
    _files.write_text(paths["html"], render_html(data, figs), parents=True)
    _files.write_text(paths["md"], render_markdown(data, figs))
    _files.write_text(paths["csv"], results_csv(data))
    _files.write_json(paths["json"], data)
    return paths


