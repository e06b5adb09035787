"""Exceptions raised by gapflyt.

Every error that a user can cause with bad input derives from
:class:`InvalidInputError`, which is also a :class:`ValueError`, so callers can
catch either. The CLI maps :class:`InvalidInputError` to exit status 2 and
:class:`NoGapFoundError` to exit status 3.
"""


class GapflytError(Exception):
    """Base class of all gapflyt errors."""


class InvalidInputError(GapflytError, ValueError):
    """Input that gapflyt cannot work with (wrong shape, type, size, content)."""


class UnknownBackendError(InvalidInputError):
    """A flow backend (or other named method) that does not exist or is unavailable."""


class NoMotionError(InvalidInputError):
    """The frames show (almost) no motion, so parallax carries no depth information."""


class NoTextureError(InvalidInputError):
    """The image has too little texture for optical flow or corner tracking."""


class NoGapFoundError(GapflytError):
    """Detection ran but found no opening that satisfies the acceptance criteria."""
