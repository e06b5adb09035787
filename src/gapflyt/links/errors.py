"""Errors of the vehicle links: a refused command, a link that does not answer, a missing extra."""

from __future__ import annotations

from gapflyt.errors import GapflytError

__all__ = ["CommandRefusedError", "LinkError", "LinkTimeoutError", "MissingExtraError"]


class LinkError(GapflytError):
    """Base class of the errors raised by a vehicle link."""


class CommandRefusedError(LinkError):
    """The vehicle answered a command with a refusal (a Tello ``error``, a MAVLink ``COMMAND_ACK`` result other than accepted)."""


class LinkTimeoutError(LinkError, TimeoutError):
    """The vehicle did not answer (a handshake, a command, its first state) within the timeout."""


class MissingExtraError(LinkError, ImportError):
    """A vehicle link needs an optional dependency that is not installed.

    Parameters
    ----------
    package : str
        The import name that failed (``djitellopy``, ``pymavlink``).
    extra : str
        The gapflyt extra that provides it (``tello``, ``mavlink``).
    note : str
        How to install it, when ``pip install gapflyt[extra]`` is not enough.
    """

    def __init__(self, package: str, extra: str, note: str = ""):
        hint = note or f"pip install 'gapflyt[{extra}]'"
        super().__init__(f"the {extra} link needs the package {package!r}, which is not installed: {hint}")
        self.package = package
        self.extra = extra
