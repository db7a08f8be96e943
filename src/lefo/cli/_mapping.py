"""The ``--map FILE`` option, one helper for every command that reads a user's recording."""

from __future__ import annotations

import argparse

__all__ = ["add_map_option", "MAP_HELP"]

MAP_HELP = ("a mapping file (TOML; see lefo.io.mapping and src/lefo/data/tue_1dof/mapping.toml) that says which "
            "column is which feature of which side, in which unit, scale and sign, and which features are absent; "
            "the trace is resampled to the working rate, a folder of trials is one dataset")


def add_map_option(p: argparse.ArgumentParser) -> None:
    """Add ``--map FILE`` (``args.map``, ``None`` when not given) to a subcommand."""
    p.add_argument("--map", default=None, metavar="FILE", help=MAP_HELP)
