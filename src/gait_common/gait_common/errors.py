"""Exceptions shared by the gait packages."""


class GaitError(Exception):
    """Base class of every error raised by gait code."""


class ImageError(GaitError):
    """An image or mask cannot be used; the message says why."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f'{reason}: {detail}')
        #: Short machine-readable reason, as on the status topic (e.g. ``bad_encoding``).
        self.reason = reason
        self.detail = detail


class ConfigError(GaitError, ValueError):
    """A parameter value is out of range or of the wrong type, or a parameter name is unknown; the message names it.

    A ``ValueError`` too, so that model objects validated like configs (superquadrics, body shapes) keep raising one.
    """
