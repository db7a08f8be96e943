"""The concealment sweep's report: one Markdown page (goals first, then the tables, the figures
by name) and the files of a sweep folder, each naming the mode (closed-loop / replay).

:func:`write_sweep` writes ``sweep.json`` (everything), ``sweep.csv`` (one row per cell ×
method × side), ``loops.csv`` (closed loop: one row per cell × method), ``trials.csv`` (a
recording joined from trials: one row per cell × method × side × trial), ``sweep.md`` and the
figures of :mod:`lefo.conceal.sweep_figures`, each file atomically.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..features import OTHER_SIDE, SIDES
from ..realtime._files import write_bytes
from .sweep import SweepResult
from .sweep_figures import figures
from .sweep_tables import (GOAL_RATE, best_method, csv_text, dataset_table, goal_lines, headline_table, jnd_table,
                           loop_table, md, ratio_table, to_json, trial_lines, trial_table)
from .sweep_transport import TRANSPORT_NOTE, tradeoff_table, transport_goal_lines, transport_table

__all__ = ["markdown", "write_sweep"]


def markdown(result: SweepResult, note: str = "", default_transport: str | None = None) -> str:
    """The whole sweep as Markdown (goals first, then the tables; figures referenced by name)."""
    cfg, j = result.config, result.config.jnd
    head = [f"# Concealment sweep ({cfg.mode})", ""]
    if note:
        head += [note, ""]
    head += [f"Mode: **{cfg.mode}**"
             + (" (the losses inside the simulator's 1 kHz loop; each receiver conceals with the method, the "
                "operator feels and the robot follows the concealed values; hold's run in the same cell is the "
                "baseline)" if cfg.mode == "closed-loop" else
                " (the recorded trace replayed with the information boundary: a receiver sees none of its own "
                "samples that depend on the lost stream during a loss run)") + ".",
             f"Grid: {len(set(r['source'] for r in result.rows))} sources × loss {', '.join(f'{r:.0%}' for r in cfg.rates)}"
             f" × mean burst {', '.join(f'{b:g}' for b in cfg.bursts)} × {len(cfg.seeds)} seeds × transport "
             f"{', '.join(cfg.transports)}; methods {', '.join(cfg.methods)}; "
             f"{result.wall_s:.1f} s wall-clock on {result.jobs} process(es).",
             f"JND: position {1e3 * j.position_m:g} mm; velocity {j.velocity.k:.0%} of the true value, floor "
             f"{j.velocity.floor:g} m/s; force {j.force.k:.0%}, floor {j.force.floor:g} N (the deadband's). "
             f"Passivity: a run is active when it generates more than {1e3 * j.active_margin_j:g} mJ beyond its "
             "loss-free reference at a port.", ""]
    lines = head
    for tr in cfg.transports:
        lines += [f"## Goals (issue 11), transport {tr}", "", "```", *goal_lines(result, tr), "```", ""]
        if GOAL_RATE in cfg.rates:
            lines += [f"Headline, transport {tr}, {GOAL_RATE:.0%} loss: RMSE of the concealed rows / hold's (mean over "
                      "sources), the fraction of concealed force samples within the JND, and the force the operator "
                      "felt against the loss-free run over hold's:", "", *md(headline_table(result, tr)), ""]
        for side in SIDES:
            lines += [f"## {side} side (receives the {OTHER_SIDE[side]}'s rows), transport {tr}", "",
                      "RMSE of the concealed rows / hold's, position / velocity / force, mean over sources; "
                      "columns: loss / mean burst.", "", *md(ratio_table(result, side, tr)), "",
                      "Fraction of concealed rows within the JND, position / velocity / force:", "",
                      *md(jnd_table(result, side, tr)), "",
                      f"Per source at {GOAL_RATE:.0%} loss, mean burst {max(cfg.bursts):g} (ratio to hold, p / v / f):", "",
                      *md(dataset_table(result, side, tr, GOAL_RATE if GOAL_RATE in cfg.rates else cfg.rates[-1],
                                      max(cfg.bursts))), ""]
        if result.loops:
            lines += [f"## Closed loop, transport {tr}", "", *md(loop_table(result, tr)), ""]
        if result.trials:
            rate = GOAL_RATE if GOAL_RATE in cfg.rates else cfg.rates[-1]
            lines += [f"## Per trial, transport {tr}", "",
                      "The recording was joined from trials: each side's best method (as in the goals above), RMSE "
                      f"of its concealed rows / hold's on each trial, p / v / f, both pooled over the seeds, at "
                      f"{rate:.0%} loss (columns: loss / mean burst; ∞: hold exact there and the method not; "
                      "`trials.csv` has every method, setting and seed).", ""]
            for side in SIDES:
                m = best_method(result, side, tr)
                if m is None:
                    continue
                lines += [f"{side} side, {m}:", "", *md(trial_table(result, side, tr, m, rate)), "", "```",
                          *trial_lines(result, side, tr, m, rate), "```", ""]
    if len(cfg.transports) > 1 or transport_table(result) is not None:
        grid, trade = transport_table(result), tradeoff_table(result)
        lines += ["## Transports (issue 15)", "", f"At 10 % loss ({TRANSPORT_NOTE}):", "",
                  *(md(grid) if grid else []), ""]
        if trade:
            lines += ["The trade-off: packets against phantoms, the force felt with hold, and what the best "
                      "concealer of each side reaches (its RMSE over hold's in the same transport):", "", *md(trade), ""]
        lines += ["```",
                  *(transport_goal_lines(result, default_transport) if default_transport else []), "```", ""]
    shown = default_transport if default_transport in cfg.transports else cfg.transports[0]
    lines += [f"Figures (transport {shown}): `sweep_ratio.png` (ratio to hold against loss), `sweep_horizon.png` (RMSE "
              "against the k-th concealed sample, hold beside every method), `sweep_passivity.png` (energy generated "
              "per port).", ""]
    return "\n".join(lines)


def write_sweep(result: SweepResult, folder: str | os.PathLike, note: str = "",
                default_transport: str | None = None) -> dict[str, Path]:
    """Write the sweep's files into ``folder`` (created); returns name → path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = {"sweep.json": write_bytes(folder / "sweep.json",
                                     (json.dumps(to_json(result), indent=1, allow_nan=False) + "\n").encode()),
           "sweep.csv": write_bytes(folder / "sweep.csv", csv_text(result.rows).encode())}
    if result.loops:
        out["loops.csv"] = write_bytes(folder / "loops.csv", csv_text(result.loops).encode())
    if result.trials:
        out["trials.csv"] = write_bytes(folder / "trials.csv", csv_text(result.trials).encode())
    for name, png in figures(result, default_transport).items():
        out[name] = write_bytes(folder / name, png)
    out["sweep.md"] = write_bytes(folder / "sweep.md", markdown(result, note, default_transport).encode())
    return out
