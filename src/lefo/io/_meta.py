"""The trace metadata that travels with a file: name, sample rate, seed, parameters (JSON)."""

from __future__ import annotations

import json
import math
import os
from typing import Any

from ..errors import DataError
from ..trace import Trace

__all__ = ["FORMAT", "VERSION", "metadata_json", "parse_metadata"]

FORMAT = "lefo-trace"
VERSION = 1


def metadata_json(trace: Trace) -> str:
    """One line of JSON: ``{"format", "version", "name", "sample_rate_hz", "seed", "params"}``."""
    meta = {"format": FORMAT, "version": VERSION, "name": trace.name,
            "sample_rate_hz": float(trace.sample_rate_hz), "seed": trace.seed, "params": trace.params}
    try:
        return json.dumps(meta, sort_keys=True, separators=(",", ":"))
    except (TypeError, ValueError) as exc:
        raise DataError(
            f"trace {trace.name!r}: its params cannot be written as JSON ({exc}); "
            "keep params to numbers, strings, lists and dicts"
        ) from None


def parse_metadata(text: str, where: str | os.PathLike) -> dict[str, Any]:
    """Check and return the metadata dict (keys of :class:`Trace` beyond the arrays)."""
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(f"{where}: the lefo metadata is not valid JSON ({exc}); "
                        "repair it or delete it (the data are read without it)") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise DataError(f"{where}: the lefo metadata must be a JSON object with "
                        f"\"format\": \"{FORMAT}\"; got {text[:80]!r}")
    if meta.get("version") != VERSION:
        raise DataError(f"{where}: lefo metadata version {meta.get('version')!r} is not supported; "
                        f"expected {VERSION} (re-write the file with this lefo)")
    rate = meta.get("sample_rate_hz")
    if not isinstance(rate, (int, float)) or isinstance(rate, bool) or not math.isfinite(rate) or rate <= 0:
        raise DataError(f"{where}: metadata sample_rate_hz must be a positive number; got {rate!r}")
    seed = meta.get("seed")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)):
        raise DataError(f"{where}: metadata seed must be an integer or null; got {seed!r}")
    params = meta.get("params", {})
    if not isinstance(params, dict):
        raise DataError(f"{where}: metadata params must be a JSON object; got {type(params).__name__}")
    return {"name": str(meta.get("name", "trace")), "sample_rate_hz": float(rate),
            "seed": seed, "params": params}
