"""Typed errors raised by the core on bad input.

Every error names the offending field and says what was expected, so a node can
answer a request with the message and a user can fix a YAML file from it.
"""

from __future__ import annotations


class GpiRosError(Exception):
    """Base class of every error raised by gpi_ros on purpose."""


class ConfigError(GpiRosError, ValueError):
    """A configuration value (scenario, parameter, request field) is invalid.

    Parameters
    ----------
    field
        Dotted path of the offending field, e.g. ``"controllers.gpi.T"``.
    message
        What was expected and what was found.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.detail = message
        super().__init__(f"{field}: {message}" if field else message)

    def under(self, prefix: str) -> "ConfigError":
        """Return the same error with ``prefix`` prepended to its field path."""
        field = f"{prefix}.{self.field}" if self.field else prefix
        return type(self)(field, self.detail)


class ShapeError(ConfigError):
    """An array has the wrong shape."""


class NotFiniteError(ConfigError):
    """An array or value contains NaN or infinity."""
