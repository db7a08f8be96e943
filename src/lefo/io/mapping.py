"""A mapping file: how a user's recording becomes a lefo trace (TOML, read with :mod:`tomllib`).

A mapping says, for each of the nine lefo features of each side, which column of the file it
comes from, in which unit, with which extra scale and sign; which column holds the time and in
which unit; which features do not exist in the recording (declared absent); the working rate
and the resampling rule of each feature group; how to find the trials of a folder and their
condition; and how to split a folder of trials. Every key is checked here, before a file is
read; a column that is not in a file is reported when that file is read
(:mod:`lefo.io.mapped`).

Example (shipped: ``src/lefo/data/tue_1dof/mapping.toml``, for the TU/e 1-DOF recordings)::

    format = "lefo-mapping"
    version = 1
    lever_arm_m = 0.075            # rad -> m (x·r) and N·m -> N (τ / r)

    [time]
    column = "t_s"
    unit = "s"                     # s, ms, us (or µs), ns

    [resample]
    rate_hz = 1000                 # the working rate (default 1000)
    position = "linear"            # linear | hold | mean
    velocity = "linear"
    force = "mean"

    [trials]
    pattern = "m2_*.csv.gz"        # which files of a folder are trials
    condition = '_(?P<condition>free_motion|spring|foam|rigid)\\d*\\.csv'

    [split]
    mode = "chronological"         # or "trials"
    fractions = [0.7, 0.1, 0.2]
    seed = 0                       # mode "trials": trials drawn by this seed, unless named:
    # train = ["m2_question1a_foam", ...]; validation = [...]; test = [...]

    [human]
    position_x = { column = "x_master_rad", unit = "rad" }
    velocity_x = { column = "v_master_filt_rad_s", unit = "rad/s" }
    force_x = { column = "negFh_master_Nm", unit = "N·m", sign = 1 }
    absent = ["position_y", "position_z", "velocity_y", "velocity_z", "force_y", "force_z"]

    [robot]
    ...

    [boundary]                     # optional
    human_force = "held"           # displayed (default) | held: what the operator's force column is

A feature's value is ``sign × scale × unit_factor × column`` with ``sign`` ±1 (default 1),
``scale`` an extra factor (default 1) and ``unit_factor`` the factor of its unit into lefo's
(m, m/s, N); angular units need ``lever_arm_m`` (top level, or per side). Every feature of a
side is either mapped or listed in ``absent``; absent features are filled with 0 and marked
absent on the trace (:attr:`lefo.trace.Trace.present`).

``[boundary] human_force`` tells a replay what the operator side's force column is, so what it
shows there while the robot's stream is lost (:class:`lefo.conceal.replay.Boundary`): the force
the device rendered (``"displayed"``, the simulator's and Chai3D's log: the robot's force as
received, so during a loss its own concealment of it), or a force that depends on the lost
stream in a way the receiver cannot model (``"held"``, e.g. a hand-force sensor on a lever:
its value at the last row before the loss run).
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..features import FEATURES, SIDES

__all__ = ["FORMAT", "VERSION", "TIME_UNITS", "FEATURE_UNITS", "RESAMPLE_RULES", "SPLIT_MODES",
           "FeatureMap", "SideMap", "Mapping", "read_mapping", "parse_mapping"]

FORMAT = "lefo-mapping"
VERSION = 1
#: Time units and their factor into seconds.
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9}
_ANGLE = {"rad": 1.0, "deg": math.pi / 180.0}
#: Units per feature group: name -> (factor into lefo's unit, needs the lever arm).
FEATURE_UNITS: dict[str, dict[str, tuple[float, bool]]] = {
    "position": {"m": (1.0, False), "cm": (1e-2, False), "mm": (1e-3, False),
                 "rad": (_ANGLE["rad"], True), "deg": (_ANGLE["deg"], True)},
    "velocity": {"m/s": (1.0, False), "cm/s": (1e-2, False), "mm/s": (1e-3, False),
                 "rad/s": (_ANGLE["rad"], True), "deg/s": (_ANGLE["deg"], True)},
    "force": {"N": (1.0, False), "mN": (1e-3, False), "N·m": (1.0, True), "N*m": (1.0, True),
              "Nm": (1.0, True), "N.m": (1.0, True)},
}
#: Resampling rules a feature group may use (see :mod:`lefo.io.resample`).
RESAMPLE_RULES: tuple[str, ...] = ("linear", "hold", "mean")
_DEFAULT_RULES = {"position": "linear", "velocity": "linear", "force": "mean"}
SPLIT_MODES: tuple[str, ...] = ("chronological", "trials")
_TOP_KEYS = {"format", "version", "lever_arm_m", "time", "resample", "trials", "split", "human", "robot",
             "description", "boundary"}
#: ``[boundary] human_force``: what the operator side's force column is, so what a replay shows in its
#: place during a loss of the robot's stream (:class:`lefo.conceal.replay.Boundary`): ``"displayed"``
#: — the force its device rendered (the robot's force as received), so its own concealment of it;
#: ``"held"`` — a force that depends on the lost stream in a way the receiver cannot model (e.g. a
#: hand-force sensor), so its value at the last row before the loss run.
HUMAN_FORCE_KINDS: tuple[str, ...] = ("displayed", "held")


@dataclass(frozen=True)
class FeatureMap:
    """One mapped feature: ``value = factor × column`` (factor = sign × scale × unit factor [/ lever arm])."""

    feature: str
    column: str
    unit: str
    scale: float
    sign: int
    factor: float  # into lefo's unit (m, m/s, N)


@dataclass(frozen=True)
class SideMap:
    """The features of one side: mapped ones (in lefo's feature order) and absent ones."""

    side: str
    features: tuple[FeatureMap, ...]
    absent: tuple[str, ...]

    @property
    def present(self) -> tuple[str, ...]:
        return tuple(f.feature for f in self.features)


@dataclass(frozen=True)
class Mapping:
    """A checked mapping file (see the module docstring for every field)."""

    source: str
    time_column: str
    time_unit: str
    rate_hz: float
    rules: dict[str, str]
    sides: dict[str, SideMap]
    pattern: str
    condition: str | None
    split_mode: str
    fractions: tuple[float, float, float]
    seed: int
    named: dict[str, tuple[str, ...]] | None  # split mode "trials": part -> trial names, or None
    human_force: str = "displayed"  # [boundary] human_force, one of HUMAN_FORCE_KINDS

    @property
    def time_factor_s(self) -> float:
        return TIME_UNITS[self.time_unit]

    def columns(self) -> tuple[str, ...]:
        """Every column the mapping reads (time first)."""
        cols = [self.time_column]
        for side in SIDES:
            cols += [f.column for f in self.sides[side].features if f.column not in cols]
        return tuple(cols)

    def condition_of(self, name: str) -> str:
        """The condition of a trial file name by ``trials.condition`` (``"all"`` without a pattern)."""
        if self.condition is None:
            return "all"
        m = re.search(self.condition, name)
        if m is None:
            raise ConfigError(f"{self.source}: trials.condition {self.condition!r} does not match the file name "
                              f"{name!r}; widen the pattern, or move the file out of the folder")
        return m.groupdict().get("condition") or m.group(0)


def _err(source: str, key: str, what: str, fix: str) -> ConfigError:
    return ConfigError(f"{source}: {key}: {what}; {fix}")


def _table(data: dict, key: str, source: str, required: bool = False) -> dict:
    value = data.get(key, None)
    if value is None:
        if required:
            raise _err(source, f"[{key}]", "missing", f"add a [{key}] table (see lefo.io.mapping's example)")
        return {}
    if not isinstance(value, dict):
        raise _err(source, key, f"expected a table, got {type(value).__name__}", f"write it as [{key}]")
    return value


def _unknown(table: dict, allowed: set[str], where: str, source: str) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise _err(source, f"{where}{extra[0]}", "unknown key", f"use one of {', '.join(sorted(allowed))}")


def _number(value: Any, key: str, source: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or (positive and value <= 0):
        raise _err(source, key, f"expected a {'positive ' if positive else ''}number, got {value!r}",
                   "write a number such as 0.075")
    return float(value)


def _feature(side: str, name: str, spec: Any, lever: float | None, source: str) -> FeatureMap:
    key = f"{side}.{name}"
    if isinstance(spec, str):
        spec = {"column": spec}
    if not isinstance(spec, dict):
        raise _err(source, key, f"expected {{ column = \"…\", unit = \"…\" }}, got {spec!r}",
                   "map it with an inline table, or list it in absent")
    _unknown(spec, {"column", "unit", "scale", "sign"}, f"{key}.", source)
    column = spec.get("column")
    if not isinstance(column, str) or not column:
        raise _err(source, f"{key}.column", f"expected a column name, got {column!r}", "name the file's column")
    group = name.split("_")[0]
    units = FEATURE_UNITS[group]
    default_unit = next(iter(units))
    unit = spec.get("unit", default_unit)
    if unit not in units:
        raise _err(source, f"{key}.unit", f"unknown unit {unit!r} for a {group}",
                   f"use one of {', '.join(units)} (or convert with scale)")
    factor, angular = units[unit]
    if angular:
        if lever is None:
            raise _err(source, f"{key}.unit", f"{unit!r} needs the lever arm to become {default_unit}",
                       "set lever_arm_m = … (metres) at the top of the file or in the side's table")
        factor = factor * lever if group != "force" else factor / lever
    scale = _number(spec.get("scale", 1.0), f"{key}.scale", source)
    sign = spec.get("sign", 1)
    if sign not in (1, -1) or isinstance(sign, bool):
        raise _err(source, f"{key}.sign", f"expected 1 or -1, got {sign!r}", "write sign = 1 or sign = -1")
    return FeatureMap(name, column, unit, scale, int(sign), float(sign) * scale * factor)


def _side(data: dict, side: str, lever: float | None, source: str) -> SideMap:
    table = _table(data, side, source, required=True)
    _unknown(table, set(FEATURES) | {"absent", "lever_arm_m"}, f"{side}.", source)
    if "lever_arm_m" in table:
        lever = _number(table["lever_arm_m"], f"{side}.lever_arm_m", source)
    absent = table.get("absent", [])
    if not isinstance(absent, list) or not all(isinstance(a, str) for a in absent):
        raise _err(source, f"{side}.absent", f"expected a list of feature names, got {absent!r}",
                   f"e.g. absent = [\"position_y\", \"force_z\"]")
    for a in absent:
        if a not in FEATURES:
            raise _err(source, f"{side}.absent", f"unknown feature {a!r}", f"use names of {', '.join(FEATURES)}")
        if a in table:
            raise _err(source, f"{side}.{a}", "mapped twice: it has a column and is also listed in absent",
                       "remove it from absent, or remove its column")
        if absent.count(a) > 1:
            raise _err(source, f"{side}.absent", f"{a!r} listed twice", "list each absent feature once")
    missing = [f for f in FEATURES if f not in table and f not in absent]
    if missing:
        raise _err(source, f"[{side}]", f"feature(s) {', '.join(missing)} neither mapped nor declared absent",
                   f"map each to a column, or add them to {side}.absent")
    mapped = tuple(_feature(side, f, table[f], lever, source) for f in FEATURES if f in table)
    if not mapped:
        raise _err(source, f"[{side}]", "the side has no features (all nine are absent)",
                   "map at least one feature of this side to a column")
    return SideMap(side, mapped, tuple(f for f in FEATURES if f in absent))


def _split(data: dict, source: str) -> tuple[str, tuple[float, float, float], int, dict | None]:
    table = _table(data, "split", source)
    _unknown(table, {"mode", "fractions", "seed", "train", "validation", "test"}, "split.", source)
    mode = table.get("mode", "chronological")
    if mode not in SPLIT_MODES:
        raise _err(source, "split.mode", f"unknown mode {mode!r}", f"use one of {', '.join(SPLIT_MODES)}")
    fractions = table.get("fractions", [0.7, 0.1, 0.2])
    if not (isinstance(fractions, list) and len(fractions) == 3
            and all(isinstance(f, (int, float)) and not isinstance(f, bool) and f > 0 for f in fractions)
            and abs(sum(fractions) - 1.0) <= 1e-9):
        raise _err(source, "split.fractions", f"expected three positive numbers summing to 1, got {fractions!r}",
                   "e.g. fractions = [0.7, 0.1, 0.2] (train, validation, test)")
    seed = table.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise _err(source, "split.seed", f"expected an integer, got {seed!r}", "write seed = 0")
    parts = {p: table[p] for p in ("train", "validation", "test") if p in table}
    named = None
    if parts:
        if mode != "trials":
            raise _err(source, f"split.{next(iter(parts))}", "trial names need mode = \"trials\"",
                       "set split.mode = \"trials\", or remove the lists")
        if set(parts) != {"train", "validation", "test"}:
            raise _err(source, "split", f"names trials for {', '.join(parts)} only",
                       "name the trials of all three parts: train, validation and test")
        seen: dict[str, str] = {}
        for part, names in parts.items():
            if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
                raise _err(source, f"split.{part}", f"expected a non-empty list of trial names, got {names!r}",
                           "name trials by file name without its suffixes")
            for n in names:
                if n in seen:
                    raise _err(source, f"split.{part}", f"trial {n!r} is also in split.{seen[n]}",
                               "put each trial in one part")
                seen[n] = part
        named = {p: tuple(v) for p, v in parts.items()}
    return mode, (float(fractions[0]), float(fractions[1]), float(fractions[2])), int(seed), named


def parse_mapping(data: dict[str, Any], source: str = "mapping") -> Mapping:
    """Check a parsed mapping (a dict as :func:`tomllib.load` returns it)."""
    if data.get("format") != FORMAT:
        raise _err(source, "format", f"expected \"{FORMAT}\", got {data.get('format')!r}",
                   f"start the file with format = \"{FORMAT}\" and version = {VERSION}")
    if data.get("version") != VERSION:
        raise _err(source, "version", f"version {data.get('version')!r} is not supported", f"write version = {VERSION}")
    _unknown(data, _TOP_KEYS, "", source)
    lever = _number(data["lever_arm_m"], "lever_arm_m", source) if "lever_arm_m" in data else None
    time = _table(data, "time", source, required=True)
    _unknown(time, {"column", "unit"}, "time.", source)
    column = time.get("column")
    if not isinstance(column, str) or not column:
        raise _err(source, "time.column", f"expected a column name, got {column!r}", "name the file's time column")
    unit = time.get("unit")
    if unit not in TIME_UNITS:
        raise _err(source, "time.unit", f"unknown unit {unit!r}", f"use one of {', '.join(TIME_UNITS)}")
    res = _table(data, "resample", source)
    _unknown(res, {"rate_hz", *_DEFAULT_RULES}, "resample.", source)
    rate = _number(res.get("rate_hz", 1000.0), "resample.rate_hz", source)
    rules = dict(_DEFAULT_RULES)
    for group in _DEFAULT_RULES:
        rule = res.get(group, rules[group])
        if rule not in RESAMPLE_RULES:
            raise _err(source, f"resample.{group}", f"unknown rule {rule!r}", f"use one of {', '.join(RESAMPLE_RULES)}")
        rules[group] = rule
    trials = _table(data, "trials", source)
    _unknown(trials, {"pattern", "condition"}, "trials.", source)
    pattern = trials.get("pattern", "*.csv*")
    condition = trials.get("condition")
    if not isinstance(pattern, str) or not pattern:
        raise _err(source, "trials.pattern", f"expected a glob such as \"*.csv.gz\", got {pattern!r}", "fix the glob")
    if condition is not None:
        try:
            re.compile(condition)
        except (re.error, TypeError) as exc:
            raise _err(source, "trials.condition", f"not a regular expression ({exc})",
                       "write a Python regex, e.g. '_(?P<condition>spring|foam)'") from None
    sides = {side: _side(data, side, lever, source) for side in SIDES}
    mode, fractions, seed, named = _split(data, source)
    boundary = _table(data, "boundary", source)
    _unknown(boundary, {"human_force"}, "boundary.", source)
    human_force = boundary.get("human_force", "displayed")
    if human_force not in HUMAN_FORCE_KINDS:
        raise _err(source, "boundary.human_force", f"unknown kind {human_force!r}",
                   f"use one of {', '.join(HUMAN_FORCE_KINDS)} (\"held\" for a hand-force sensor)")
    return Mapping(source, column, unit, rate, rules, sides, pattern, condition, mode, fractions, seed, named,
                   human_force)


def read_mapping(path: str | os.PathLike) -> Mapping:
    """Read and check a mapping file (TOML); every error names the key and the fix."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"--map {path}: no such file (give the path of a mapping .toml file)")
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        hint = (" (a key given twice: e.g. a feature mapped twice; keep one)" if "overwrite" in str(exc).lower()
                else "")
        raise ConfigError(f"{path}: not valid TOML: {exc}{hint}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a UTF-8 text file; a mapping is TOML text") from None
    return parse_mapping(data, str(path))
