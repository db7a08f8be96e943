"""One recording of the authors' archive: a ``*Client.csv`` / ``*Server.csv`` pair.

File layout (read by position, not by name; a header row is present):

====  =========================================================
col   content
====  =========================================================
0     ``Timestamp``, microseconds on the recording machine's clock
1–3   position x y z (m)
4–6   velocity x y z (m/s)
7–9   force x y z (N)
10    ``PacketRate`` or ``ForcePacketRate`` (either name, or absent); not used
====  =========================================================

Sides: Client is the human (operator) side and Server the robot (remote) side, as public
code that loads the archive assumes (the archive does not say); ``client_side="robot"``
swaps them.

Alignment rule: the two machines' clocks are independent (offset by seconds), so absolute
timestamps are not comparable. Each file's clock is taken to start at its own first
timestamp, i.e. the two recordings are assumed to start together: local time
``t = (Timestamp - Timestamp[0]) µs``. When the starts are known to differ, pass
``server_offset_s`` (the server's first sample happened that many seconds after the
client's). Cross-correlating positions is not used: the robot follows the operator after
the network delay, so a correlation peak would remove that delay, which is part of the
signal. The accuracy of the alignment is that of the recordings' common start.

Resampling onto one grid ``k / sample_rate_hz`` (1 kHz) covering the overlap of the two
sides: position and velocity by linear interpolation (smooth signals), force by zero-order
hold (the value of the last sample at or before the grid instant), so that the
deadband-held steps of the displayed force are kept, not smeared into ramps. Grid and
timestamps are computed in integer microseconds, so a sample exactly on the grid is
returned exactly.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ConfigError, DataError
from ..features import N_FEATURES, OTHER_SIDE, SIDES
from ..trace import Trace
from .._files import atomic_files
from ._checks import (MAX_ROWS, TIME_UNITS, ReadOptions, check_finite, check_gaps, check_increasing,
                      check_plausible, infer_time_unit, numeric_matrix)
from ._csv import read_first_line, read_numeric_csv

__all__ = ["CLIENT_SUFFIX", "SERVER_SUFFIX", "PACKET_RATE_NAMES", "ARCHIVE_HEADER",
           "archive_pair", "read_archive_side", "resample_sides", "read_archive_pair",
           "write_archive_recording"]

log = logging.getLogger(__name__)

CLIENT_SUFFIX = "Client.csv"
SERVER_SUFFIX = "Server.csv"
#: The two names the archive uses for its last column (both accepted, as is its absence).
PACKET_RATE_NAMES: tuple[str, str] = ("PacketRate", "ForcePacketRate")
#: Header written by :func:`write_archive_recording` for columns 0–9.
ARCHIVE_HEADER: tuple[str, ...] = (
    "Timestamp", "PositionX", "PositionY", "PositionZ", "VelocityX", "VelocityY", "VelocityZ",
    "ForceX", "ForceY", "ForceZ",
)
_N_COLS = 1 + N_FEATURES  # timestamp + 9 features
_US = 1_000_000  # microseconds per second


def archive_pair(path: str | os.PathLike) -> tuple[Path, Path]:
    """``(client, server)`` paths from either file of a pair; a missing partner is a DataError."""
    path = Path(path)
    name = path.name
    if name.endswith(CLIENT_SUFFIX):
        client, server = path, path.with_name(name[: -len(CLIENT_SUFFIX)] + SERVER_SUFFIX)
    elif name.endswith(SERVER_SUFFIX):
        client, server = path.with_name(name[: -len(SERVER_SUFFIX)] + CLIENT_SUFFIX), path
    else:
        raise DataError(f"{path}: an archive recording is named *{CLIENT_SUFFIX} or *{SERVER_SUFFIX}")
    if not path.is_file():
        raise DataError(f"{path}: no such file (check the path)")
    partner = server if path == client else client
    if not partner.is_file():
        raise DataError(f"{path}: its partner {partner.name} is missing in {path.parent}; "
                        f"a recording needs both *{CLIENT_SUFFIX} and *{SERVER_SUFFIX}")
    return client, server


def _no_header(path: Path) -> None:
    """The archive layout has a header row: a first line of numbers is refused (it would be lost)."""
    first = read_first_line(path).strip()
    cell = first.split(",", 1)[0].strip()
    try:
        float(cell)
    except ValueError:
        return
    raise DataError(f"{path}: line 1 ({first[:60]!r}) holds numbers, not the header row the archive layout "
                    f"starts with ({', '.join(ARCHIVE_HEADER[:3])}, …); add the header line "
                    f"({','.join(ARCHIVE_HEADER)},PacketRate) so the first sample is not taken for it")


def _side_converter(path: Path) -> Callable[[pd.DataFrame, int], np.ndarray]:
    """Checks and float conversion of one chunk of an archive CSV (columns by position)."""
    first_data_line = 2  # header on line 1

    def convert(frame: pd.DataFrame, row0: int) -> np.ndarray:
        k = frame.shape[1]
        names = [str(c).strip() for c in frame.columns]
        if k < _N_COLS:
            raise DataError(
                f"{path}: has {k} column(s) ({', '.join(names)}); expected at least {_N_COLS} by "
                "position: Timestamp (µs), position x y z, velocity x y z, force x y z, then "
                "optionally PacketRate / ForcePacketRate"
            )
        extra = frame.iloc[:, _N_COLS + 1:]
        if extra.shape[1] and extra.notna().to_numpy().any():
            raise DataError(
                f"{path}: has {k} columns; expected {_N_COLS} or {_N_COLS + 1} (Timestamp, 9 features, "
                f"packet rate); column {_N_COLS + 1} ({names[_N_COLS + 1]!r}) onwards is not part "
                "of the archive layout"
            )
        labels = [f"{j} ({names[j]!r})" for j in range(_N_COLS)]
        values = numeric_matrix(frame.iloc[:, :_N_COLS], path, first_data_line, labels, row0=row0)
        check_finite(values, labels, path, first_data_line, row0=row0)
        return values

    return convert


def read_archive_side(path: str | os.PathLike, options: ReadOptions | None = None
                      ) -> tuple[np.ndarray, np.ndarray, str | None]:
    """One archive CSV: ``(timestamps (n,) float64 as in the file, values (n, 9), last column name or None)``.

    The header row is required; timestamps and values are checked to be finite (their unit,
    order and gaps are checked by :func:`read_archive_pair` once the unit is known); at most
    ``options.max_rows`` rows are read (in chunks).
    """
    options = options or ReadOptions()
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such file (check the path)")
    if path.stat().st_size == 0:
        raise DataError(f"{path}: the file is empty; expected a header row (Timestamp, position, "
                        "velocity, force, PacketRate) and data rows")
    _no_header(path)
    names, values = read_numeric_csv(path, skiprows=0, header=0, max_rows=options.max_rows,
                                     convert=_side_converter(path))
    if values.shape[0] == 0:
        raise DataError(f"{path}: has a header but no data rows; expected at least one sample")
    last = names[_N_COLS] if len(names) > _N_COLS else None
    if last is not None and last not in PACKET_RATE_NAMES:
        log.debug("%s: last column %r is not one of %s; ignored", path, last, PACKET_RATE_NAMES)
    return values[:, 0], values[:, 1:], last


def _stamps_us(path: Path, raw: np.ndarray, unit: str, options: ReadOptions) -> np.ndarray:
    """Timestamps in µs, checked: exactly representable, increasing, no gap beyond ``options.max_gap_samples``."""
    stamps = raw * TIME_UNITS[unit]
    label = f"0 ({ARCHIVE_HEADER[0]!r})"
    if np.abs(stamps).max() >= 2.0 ** 53:
        raise DataError(f"{path}: column {label} (read as {unit}): values beyond 2**53 µs cannot be "
                        "represented exactly; expected a recording's clock")
    check_increasing(stamps, label, path, 2, unit="µs")
    period = float(np.median(np.diff(stamps))) if stamps.shape[0] > 1 else 0.0
    check_gaps(stamps, period, options.max_gap_samples, label, path, 2, unit="µs")
    return stamps


def _units(client: Path, raw_c: np.ndarray, server: Path, raw_s: np.ndarray, options: ReadOptions) -> str:
    """The timestamp unit of both files: given, or inferred from each file's spacing (they must agree)."""
    if options.timestamp_unit is not None:
        return options.timestamp_unit
    (uc, dc), (us, ds) = infer_time_unit(raw_c, client), infer_time_unit(raw_s, server)
    if uc != us:
        raise DataError(f"{client.name} and {server.name} disagree on the timestamp unit: median steps "
                        f"{dc:.6g} ({uc}) and {ds:.6g} ({us}); give timestamp_unit (s, ms, us or ns) to say "
                        f"which, or fix the file whose clock is in another unit")
    if uc != "us":
        log.warning("%s / %s: timestamps read as %s (median step %.6g), not the archive's µs",
                    client, server.name, uc, dc)
    else:
        log.info("%s / %s: timestamps read as µs (median step %.6g)", client, server.name, dc)
    return uc


def resample_sides(t_client_us: np.ndarray, v_client: np.ndarray, t_server_us: np.ndarray,
                   v_server: np.ndarray, *, sample_rate_hz: float = 1000.0, server_offset_s: float = 0.0,
                   max_rows: int = MAX_ROWS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Align two sides by their starts and resample onto one grid over their overlap.

    Args:
        t_client_us, t_server_us: (n,), (m,) strictly increasing timestamps, µs, any origin.
        v_client, v_server: (n, 9), (m, 9) samples.
        sample_rate_hz: grid rate (Hz).
        server_offset_s: seconds from the client's first sample to the server's.
        max_rows: most grid rows (a longer overlap is a DataError before anything is allocated).

    Returns:
        ``(time_s (K,), client (K, 9), server (K, 9))`` with ``time_s = k / sample_rate_hz``
        from the start of the overlap.
    """
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise ConfigError(f"sample_rate_hz must be a positive number; got {sample_rate_hz!r}")
    tc = t_client_us - t_client_us[0]  # local clock from the file's first sample (µs)
    ts = t_server_us - t_server_us[0] + round(server_offset_s * _US)
    start, stop = max(tc[0], ts[0]), min(tc[-1], ts[-1])
    if stop < start:
        raise DataError(
            f"the two sides do not overlap in time (client 0–{tc[-1] / _US:.6g} s, server "
            f"{ts[0] / _US:.6g}–{ts[-1] / _US:.6g} s after alignment); check server_offset_s"
        )
    step_us = _US / sample_rate_hz
    count = int(math.floor((stop - start) / step_us + 1e-9)) + 1
    if count > max_rows:
        raise DataError(f"the overlap of the two sides spans {(stop - start) / _US:.6g} s: {count} samples at "
                        f"{sample_rate_hz:g} Hz, more than max_rows={max_rows}; check the timestamps' unit and gaps")
    grid = start + np.arange(count, dtype=np.float64) * step_us  # (K,) µs
    out = []
    for t, v in ((tc, v_client), (ts, v_server)):
        side = np.empty((count, N_FEATURES), dtype=np.float64)
        for j in range(6):  # position, velocity: linear interpolation
            side[:, j] = np.interp(grid, t, v[:, j])
        hold = np.searchsorted(t, grid, side="right") - 1  # force: zero-order hold
        side[:, 6:] = v[hold, 6:]
        out.append(side)
    return np.arange(count, dtype=np.float64) / sample_rate_hz, out[0], out[1]


def read_archive_pair(path: str | os.PathLike, *, client_side: str = "human",
                      sample_rate_hz: float = 1000.0, server_offset_s: float = 0.0,
                      name: str | None = None, options: ReadOptions | None = None) -> Trace:
    """Read a recording from either of its files, aligned and resampled (module docstring).

    ``options`` (:class:`~lefo.io.ReadOptions`): row limit, gap threshold, plausible value
    ranges, and the timestamp unit (inferred from the spacing by default).
    """
    options = options or ReadOptions()
    if client_side not in SIDES:
        raise ConfigError(f"client_side must be one of {SIDES}; got {client_side!r}")
    client, server = archive_pair(path)
    raw_c, v_c, last_c = read_archive_side(client, options)
    raw_s, v_s, last_s = read_archive_side(server, options)
    unit = _units(client, raw_c, server, raw_s, options)
    t_c, t_s = _stamps_us(client, raw_c, unit, options), _stamps_us(server, raw_s, unit, options)
    for file, v in ((client, v_c), (server, v_s)):
        labels = [f"{j} ({h!r})" for j, h in enumerate(ARCHIVE_HEADER)][1:]
        if options.value_limits is not None:
            check_plausible(v, labels, file, 2, options.value_limits)
    try:
        time, a, b = resample_sides(t_c, v_c, t_s, v_s, sample_rate_hz=sample_rate_hz,
                                    server_offset_s=server_offset_s, max_rows=options.max_rows)
    except DataError as exc:
        raise DataError(f"{client} / {server.name}: {exc}") from None
    sides = {client_side: a, OTHER_SIDE[client_side]: b}
    params = {
        "source": "archive", "client_file": client.name, "server_file": server.name, "timestamp_unit": unit,
        "client_side": client_side, "alignment": "start", "server_offset_s": float(server_offset_s),
        "clock_offset_s": float(t_s[0] - t_c[0]) / _US,
        "resampling": {"position": "linear", "velocity": "linear", "force": "zero-order hold"},
        "client_rows": int(t_c.shape[0]), "server_rows": int(t_s.shape[0]),
        "client_last_column": last_c, "server_last_column": last_s,
    }
    stem = client.name[: -len(CLIENT_SUFFIX)] or client.parent.name
    return Trace(time=time, human=sides["human"], robot=sides["robot"], name=name or stem,
                 sample_rate_hz=float(sample_rate_hz), seed=None, params=params)


def _packet_rate(values: np.ndarray, rows_per_s: int, force_only: bool) -> np.ndarray:
    """Rows per second whose (force) values changed from the row before, over the last second."""
    cols = values[:, 6:] if force_only else values
    changed = np.zeros(values.shape[0], dtype=np.int64)
    changed[1:] = (np.diff(cols, axis=0) != 0).any(axis=1)
    total = np.cumsum(changed)
    before = np.concatenate([np.zeros(rows_per_s, dtype=np.int64), total[:-rows_per_s]])[: total.shape[0]]
    return total - before


def write_archive_recording(
    trace: Trace, folder: str | os.PathLike, stem: str, *, client_side: str = "human",
    client_start_us: int = 1_000_000_000, clock_offset_s: float = 3.2, jitter_us: float = 0.0,
    packet_rate_name: str | None = "PacketRate", seed: int = 0,
) -> tuple[Path, Path]:
    """Write ``trace`` as ``folder/{stem}Client.csv`` and ``{stem}Server.csv`` in the archive layout.

    Args:
        client_side: the side written to the Client file (the other goes to Server).
        client_start_us: the client clock's first timestamp (µs).
        clock_offset_s: the server clock reads this many seconds more than the client's.
        jitter_us: each timestamp after the first is moved by a uniform integer in
            ±jitter_us (seeded); the first is not, so both files start at the same instant
            as the reader's alignment rule assumes. Must stay below half the sample period.
        packet_rate_name: ``"PacketRate"``, ``"ForcePacketRate"`` or ``None`` (no last
            column). Its values are the rows per second whose values (force values for
            ``ForcePacketRate``) changed, over the trailing second: a stand-in, never read.
        seed: seed of the jitter.

    Both files are written atomically, together. Returns ``(client_path, server_path)``.
    """
    if client_side not in SIDES:
        raise ConfigError(f"client_side must be one of {SIDES}; got {client_side!r}")
    if packet_rate_name is not None and packet_rate_name not in PACKET_RATE_NAMES:
        raise ConfigError(f"packet_rate_name must be one of {PACKET_RATE_NAMES} or None; "
                          f"got {packet_rate_name!r}")
    base_us = np.round((trace.time - trace.time[0]) * _US).astype(np.int64)  # (n,)
    if base_us.shape[0] > 1:
        min_step = int(np.diff(base_us).min())
        if not (0 <= jitter_us < min_step / 2):
            raise ConfigError(f"jitter_us must be in [0, {min_step / 2:g}) µs (half the smallest "
                              f"sample step) to keep timestamps increasing; got {jitter_us!r}")
    rng = np.random.default_rng(seed)
    rows_per_s = max(1, int(round(trace.sample_rate_hz)))
    starts = {"Client": int(client_start_us), "Server": int(client_start_us) + int(round(clock_offset_s * _US))}
    frames = {}
    for role, side in (("Client", client_side), ("Server", OTHER_SIDE[client_side])):
        jitter = np.round(rng.uniform(-jitter_us, jitter_us, size=base_us.shape[0])).astype(np.int64)
        jitter[0] = 0
        frame = pd.DataFrame(trace.side(side), columns=list(ARCHIVE_HEADER[1:]))
        frame.insert(0, ARCHIVE_HEADER[0], starts[role] + base_us + jitter)
        if packet_rate_name is not None:
            frame[packet_rate_name] = _packet_rate(trace.side(side), rows_per_s,
                                                   packet_rate_name == "ForcePacketRate")
        frames[role] = frame
    folder = Path(folder)
    names = {"Client": f"{stem}{CLIENT_SUFFIX}", "Server": f"{stem}{SERVER_SUFFIX}"}
    with atomic_files(folder, list(names.values())) as tmp:
        for role, frame in frames.items():
            with open(tmp[names[role]], "w", encoding="utf-8", newline="") as fh:
                frame.to_csv(fh, index=False, lineterminator="\n")
    return folder / names["Client"], folder / names["Server"]
