"""The exceptions lefo raises at its public boundary.

Every error message says what was given (file, argument, column or row), what was expected,
what was found, and how to fix it. The CLI prints the message of any :class:`LefoError`
and exits with status 2, without a traceback.
"""

from __future__ import annotations

__all__ = ["LefoError", "DataError", "ConfigError", "CheckpointError", "MissingExtraError"]


class LefoError(Exception):
    """Base class of every error lefo raises on purpose."""


class DataError(LefoError, ValueError):
    """A trace, file or array is missing, malformed, or unfit for its use."""


class ConfigError(LefoError, ValueError):
    """An argument or configuration value is out of range or inconsistent."""


class CheckpointError(LefoError, ValueError):
    """A checkpoint is missing, corrupt, truncated, or from another layout or version."""


class MissingExtraError(LefoError, ImportError):
    """An optional dependency is not installed; the message names the ``pip install`` to run."""
