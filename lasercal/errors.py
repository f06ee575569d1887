"""Errors and warnings raised by lasercal.

Every error a user can cause derives from :class:`LasercalError`, so the CLI can turn it into one
line on stderr and a non-zero exit. Errors about bad arguments also derive from ``ValueError``.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "DegenerateGeometryError",
    "InputImageError",
    "ConfigError",
    "LasercalError",
    "LasercalWarning",
    "PoseFileError",
    "RigFileError",
    "WorldFileError",
    "require_positive",
]


class LasercalError(Exception):
    """Base class of every error lasercal raises on purpose."""


class ConfigError(LasercalError, ValueError):
    """An argument or configuration value is out of range, of the wrong shape or unknown."""


def require_positive(config: Any, *names: str) -> None:
    """Raise :class:`ConfigError` naming the first of ``config``'s fields ``names`` not > 0.

    For a config dataclass's ``__post_init__``; NaN is not > 0.

    Parameters
    ----------
    config : object
        Its class name leads the message (``SweepConfig.step_rad: expected > 0, got 0.0``).
    *names : str
        Field names.

    Raises
    ------
    ConfigError
    """
    for name in names:
        if not getattr(config, name) > 0:
            raise ConfigError(f"{type(config).__name__}.{name}: expected > 0, got "
                              f"{getattr(config, name)}")


class RigFileError(LasercalError, ValueError):
    """A rig file is missing, unreadable, or has a missing or malformed key."""


class WorldFileError(LasercalError, ValueError):
    """A world or scene file is missing, unreadable, or has a missing or malformed field."""


class PoseFileError(LasercalError, ValueError):
    """A pose file is missing, unreadable, or malformed."""


class InputImageError(LasercalError, ValueError):
    """Input images are missing, unreadable, of mixed sizes, or too few to use."""


class DegenerateGeometryError(LasercalError, ValueError):
    """The data cannot determine what was asked (for example stripe points that span no plane)."""


class LasercalWarning(UserWarning):
    """A recoverable problem: a skipped file, a weak fit, a narrow range of poses."""
