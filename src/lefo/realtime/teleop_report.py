"""The report of a live session: each receiver scored against the truth, beside hold and beside
the session's in-process twin, and a short text form.

Per receiving side (``operator`` receives the robot's rows, ``remote`` the human's):

- ``concealment``: the rows it concealed (the transport said its value was stale or superseded),
  the RMSE per feature group (position m, velocity m/s, force N) of the remote rows it used against
  the remote side's true rows, on the concealed rows and on all rows; the truth is the peer's live
  rows in closed loop and the recording in replay;
- ``in_process``: the same figures from the session's in-process twin
  (:func:`lefo.realtime.session_setup.in_process`: the same sides, schedules and kernels, no
  sockets), for the session's method and for hold, and their ratio (method / hold): hold's figure
  beside every number;
- ``departure``: how far the live rows departed from the twin's (max |Δ| of the rows used and of
  the side's own rows, and the first tick where they differ): 0 when every packet was handed on at
  its scheduled tick.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..conceal.yardsticks import ratio_to_hold
from ..features import GROUPS, OTHER_SIDE
from .conceal import run_lengths

__all__ = ["receiver_scores", "score_endpoints", "problems", "format_report", "ROLE"]

ROLE = {"human": "operator", "robot": "remote"}


def _rmse(used: np.ndarray, true: np.ndarray, mask: np.ndarray) -> dict[str, float | None]:
    if not mask.any():
        return {g: None for g in GROUPS}
    err = used[mask] - true[mask]
    out = {g: float(np.sqrt(np.mean(err[:, sl] ** 2))) for g, sl in GROUPS.items()}
    return {g: (v if np.isfinite(v) else None) for g, v in out.items()}


def _figures(used: np.ndarray, true: np.ndarray, state: np.ndarray) -> dict[str, Any]:
    concealed = state != 0
    runs = run_lengths(concealed)
    return {"rows": int(used.shape[0]), "concealed_rows": int(concealed.sum()),
            "longest_concealed_run": int(runs.max()) if runs.size else 0,
            "rmse_concealed": _rmse(used, true, concealed), "rmse_all": _rmse(used, true, np.ones(len(used), bool))}


def _first_difference(a: np.ndarray, b: np.ndarray) -> int:
    diff = np.flatnonzero(np.any(a != b, axis=tuple(range(1, a.ndim))) if a.ndim > 1 else a != b)
    return int(diff[0]) if diff.size else -1


def receiver_scores(live: dict[str, np.ndarray], true: np.ndarray, twin: dict[str, Any], hold_twin: dict[str, Any],
                    twin_true: np.ndarray, hold_true: np.ndarray) -> dict[str, Any]:
    """The scores of one receiver: ``live`` holds its arrays (used, state, rows); ``twin`` /
    ``hold_twin`` the in-process sides' (used, state, rows) with the method and with hold, scored
    against their own truths (in closed loop the remote rows differ from run to run)."""
    rows = live["used"].shape[0]
    method = _figures(twin["used"][:rows], twin_true[:rows], twin["state"][:rows])
    hold = _figures(hold_twin["used"][:rows], hold_true[:rows], hold_twin["state"][:rows])
    ratio = {g: ratio_to_hold(method["rmse_concealed"][g] or np.nan, hold["rmse_concealed"][g] or np.nan)
             for g in GROUPS}
    ratio = {g: (float(v) if np.isfinite(v) else None) for g, v in ratio.items()}
    departure = {}
    for name in ("used", "rows", "state"):
        a, b = live[name], twin[name][:rows]
        d = np.abs(a.astype(np.float64) - b.astype(np.float64))
        departure[name] = {"max_abs": float(d.max()) if d.size else 0.0, "first_tick": _first_difference(a, b)}
    return {"concealment": _figures(live["used"], true[:rows], live["state"]),
            "in_process": {"method": method, "hold": hold, "ratio_to_hold_concealed": ratio},
            "departure_from_in_process": departure}


def score_endpoints(endpoints: dict[str, dict[str, Any]], live: dict[str, dict[str, np.ndarray]],
                    truth: dict[str, np.ndarray] | None, twin: dict[str, dict[str, Any]]) -> None:
    """Add :func:`receiver_scores` to each endpoint's entry that wrote its arrays. ``truth``: replay,
    side → the remote rows it receives (the recording); None in closed loop, where the truth is the
    peer's rows of the same run (live; the twin's for the twin)."""
    for side, arrays in live.items():
        peer = OTHER_SIDE[side]
        if truth is not None:
            true = twin_true = hold_true = truth[side]
        else:
            n = arrays["used"].shape[0]
            true = live[peer]["rows"] if peer in live else np.full((n, arrays["used"].shape[1]), np.nan)
            twin_true, hold_true = twin["method"][peer]["rows"], twin["hold"][peer]["rows"]
        rows = min(arrays["used"].shape[0], true.shape[0])
        cut = {k: v[:rows] for k, v in arrays.items()}
        endpoints[ROLE[side]].update(receiver_scores(cut, true[:rows], twin["method"][side], twin["hold"][side],
                                                     twin_true, hold_true))


def problems(report: dict[str, Any]) -> list[str]:
    """Why a session did not complete (empty when both endpoints ran every row and exited 0)."""
    out = [f"interrupted by {report['interrupted']}"] if report.get("interrupted") else []
    for role, e in report["endpoints"].items():
        if "error" in e:
            out.append(f"the {role} endpoint {e['error'][len('the endpoint '):]} (exit code {e['exit_code']})")
            continue
        if e["exit_code"] != 0:
            out.append(f"the {role} endpoint exited with code {e['exit_code']}")
        if e["rows"] < report["rows"]:
            out.append(f"the {role} endpoint committed {e['rows']} of {report['rows']} rows"
                       + (f" (stopped by {e['stopped_by_signal']})" if e.get("stopped_by_signal") else ""))
    return out


def _fmt(v: float | None, spec: str = ".4g") -> str:
    return "–" if v is None else format(v, spec)


def _endpoint_lines(role: str, e: dict[str, Any], period_us: int) -> list[str]:
    s, p = e["sent"], e["packets"]
    c = e["concealment"]
    lines = [f"[{role}] ({e['side']} side, receives the {'robot' if e['side'] == 'human' else 'human'}'s rows) "
             f"ticks {e['ticks']}, rows {e['rows']}, exit {e['exit_code']}"
             + (f", stopped by {e['stopped_by_signal']}" if e.get("stopped_by_signal") else ""),
             f"  sent: data {s['data']}, re-sends {s['resends']}, keep-alives {s['keepalives']}, acks {s['acks']} "
             f"(+{s['duplicated']} duplicates)",
             f"  received: {p['dropped_by_impairment']} dropped by the ingress impairment stage; data {p['data']}, re-sends {p['resends']}, keep-alives {p['keepalives']}, acks {p['acks']}; "
             f"on time {p['on_time']}, late {p['late']}, duplicate {p['duplicate']}, stale {p['stale']}, reordered "
             f"{p['reordered']}, malformed {p['malformed_total']}, rejected {p['rejected_total']}",
             f"  concealed {c['concealed_rows']} rows (longest run {c['longest_concealed_run']})"
             f"{', OUTAGE: peer silent' if e['outage'] else ''}; RMSE on them: "
             + ", ".join(f"{g} {_fmt(c['rmse_concealed'][g])}" for g in GROUPS)]
    ip = e["in_process"]
    lines.append("  in-process twin, RMSE on concealed rows, method / hold: " + ", ".join(
        f"{g} {_fmt(ip['method']['rmse_concealed'][g])} / {_fmt(ip['hold']['rmse_concealed'][g])} "
        f"(× {_fmt(ip['ratio_to_hold_concealed'][g], '.3f')})" for g in GROUPS))
    d = e["departure_from_in_process"]
    lines.append(f"  departure from the twin: used rows max |Δ| {d['used']['max_abs']:.3g} (first tick "
                 f"{d['used']['first_tick']}), own rows {d['rows']['max_abs']:.3g}, receiver state first differs at "
                 f"{d['state']['first_tick']} (the earliest tick a packet came in after: {e['first_late_due']})")
    ru, cu, cc = e["receive_path_us"], e["compute_us"], e["compute_cpu_us"]
    lines.append(f"  receive path (the side's tick) p50 {ru['p50']:.1f} µs, p99 {ru['p99']:.1f} µs; whole tick (wall) "
                 f"p50 {cu['p50']:.1f} µs, p99 {cu['p99']:.1f} µs, max {cu['max']:.1f} µs; CPU p50 {cc['p50']:.1f} µs")
    lines.append(f"  ticks that missed their {period_us / 1000:g} ms deadline: {e['missed_deadlines']} of {e['ticks']}")
    return lines


def format_report(report: dict[str, Any]) -> str:
    """A short human-readable report of :func:`lefo.realtime.teleop.run_teleop`."""
    c = report["config"]
    lines = [f"lefo teleop ({report['mode']}): {report['source']}, {report['rows']} rows ({c['duration_s']:g} s), "
             f"method {c['method']}, transport {c['transport']}, loss {c['loss_rate']:.0%} (mean burst "
             f"{c['burst_mean']:g}), delay {report['link']['delay_ms']:g} ms, jitter {report['link']['jitter_ms']:g} ms, "
             f"duplicate {c['duplicate']:.0%}",
             "boundary: " + ("none (closed loop: each side's own rows are what it computed)" if report["boundary"] is None
                             else "; ".join(f"{s} side hides its own {', '.join(b['hidden_own_features']) or 'nothing'} "
                                            "while concealing" for s, b in report["boundary"].items()))]
    if report.get("problems"):
        lines.append("INCOMPLETE SESSION: " + "; ".join(report["problems"]))
    for role, e in report["endpoints"].items():
        if "error" in e:
            lines.append(f"[{role}] {e['error']} (exit code {e['exit_code']})")
            continue
        lines += _endpoint_lines(role, e, c["period_us"])
    return "\n".join(lines)
