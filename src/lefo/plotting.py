"""Figures of haptic traces (matplotlib, Agg backend; files written atomically).

:func:`plot_trace` draws a 3 × 3 grid: rows position (mm), velocity (mm/s), force (N),
columns x, y, z; the human side (device) solid, the robot side (proxy) dashed, and the
contact phases (robot force above a small threshold) shaded.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from ._files import atomic_file
from .errors import DataError
from .features import GROUPS
from .trace import Trace

__all__ = ["plot_trace", "contact_mask", "CONTACT_FORCE_N"]

log = logging.getLogger(__name__)

#: A sample is "in contact" when the robot-side force norm exceeds this (N).
CONTACT_FORCE_N = 1e-3

_ROWS = (("position", "position (mm)", 1e3), ("velocity", "velocity (mm/s)", 1e3), ("force", "force (N)", 1.0))


def contact_mask(trace: Trace, threshold_n: float = CONTACT_FORCE_N) -> np.ndarray:
    """bool (n,): where the robot-side contact force norm exceeds ``threshold_n``."""
    return np.linalg.norm(trace.robot[:, GROUPS["force"]], axis=1) > threshold_n


def _save_png_palette(fig, fh, dpi: int) -> None:
    """PNG with a 64-colour palette: about 4x smaller than RGBA, no visible difference here."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    buf.seek(0)
    with Image.open(buf) as im:
        im.convert("RGB").quantize(colors=64).save(fh, format="PNG", optimize=True)


def plot_trace(trace: Trace, path: str | os.PathLike, *, title: str | None = None,
               dpi: int = 80, compact: bool = True) -> Path:
    """Draw ``trace`` into the image file ``path`` (format from its suffix, e.g. .png); returns it.

    ``compact`` writes PNGs with a 64-colour palette (small files for docs and reports).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    out = Path(path)
    if not out.parent.is_dir():
        raise DataError(f"cannot write {out}: folder {out.parent} does not exist (create it first)")
    fmt = out.suffix.lstrip(".").lower()
    if fmt not in ("png", "pdf", "svg", "jpg", "jpeg"):
        raise DataError(f"{out}: unsupported image type {out.suffix!r}; use .png, .pdf, .svg or .jpg")
    if len(trace) == 0:
        raise DataError(f"trace {trace.name!r} is empty; nothing to plot")
    t = trace.time - trace.time[0]
    contact = contact_mask(trace)
    fig = Figure(figsize=(13, 7.5), layout="constrained")
    axes = fig.subplots(3, 3, sharex=True)
    for r, (group, label, scale) in enumerate(_ROWS):
        cols = GROUPS[group]
        for c, axis_name in enumerate("xyz"):
            ax = axes[r, c]
            ax.fill_between(t, 0, 1, where=contact, transform=ax.get_xaxis_transform(),
                            color="tab:orange", alpha=0.15, linewidth=0,
                            label="contact" if (r, c) == (0, 0) else None)
            ax.plot(t, trace.human[:, cols][:, c] * scale, color="tab:blue", lw=0.8,
                    label="human (device)" if (r, c) == (0, 0) else None)
            ax.plot(t, trace.robot[:, cols][:, c] * scale, color="tab:red", lw=0.8, ls="--",
                    label="robot (proxy)" if (r, c) == (0, 0) else None)
            if r == 0:
                ax.set_title(axis_name)
            if c == 0:
                ax.set_ylabel(label)
            if r == 2:
                ax.set_xlabel("time (s)")
            ax.grid(alpha=0.3, lw=0.5)
    fig.legend(loc="outside upper right", ncols=3, fontsize="small")
    fig.suptitle(title or f"{trace.name}  ({len(trace)} samples, "
                 f"contact {100 * contact.mean():.0f} %)", x=0.02, ha="left")
    with atomic_file(out, "wb") as fh:
        if fmt == "png" and compact:
            _save_png_palette(fig, fh, dpi)
        else:
            fig.savefig(fh, format="jpeg" if fmt == "jpg" else fmt, dpi=dpi)
    log.debug("wrote %s", out)
    return out
