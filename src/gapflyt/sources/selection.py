"""Which frames of a source to read: ``--start`` / ``--start-time``, ``--frames``, ``--step``."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import TypeVar

from gapflyt._shared.validation import check_integer, check_real
from gapflyt.errors import InvalidInputError

__all__ = ["FrameSelection", "select"]

T = TypeVar("T")

#: Slack on ``start_time_s`` so a frame stamped at exactly the requested time
#: is kept despite the rounding of pts × time_base or nanosecond stamps, seconds.
TIME_TOLERANCE_S = 1e-6


@dataclass(frozen=True)
class FrameSelection:
    """Frames to read from a source, applied identically by every source.

    Parameters
    ----------
    start : int, optional
        Index of the first frame (0-based, >= 0). Exclusive with `start_time_s`.
    start_time_s : float, optional
        Time of the first frame, seconds (>= 0), on the source's clock
        (:attr:`~gapflyt.sources.frame.Frame.time_s`); the first frame at or
        after it is taken. Image files carry no time, so they refuse it.
    frames : int, optional
        Number of frames to yield at most (>= 1); None reads to the end.
    step : int
        Take every `step`-th frame from the first one (>= 1).
    """

    start: int | None = None
    start_time_s: float | None = None
    frames: int | None = None
    step: int = 1

    def __post_init__(self):
        object.__setattr__(self, "start", check_integer(self.start, "start", 0, allow_none=True))
        object.__setattr__(
            self, "start_time_s", check_real(self.start_time_s, "start_time_s", 0.0, allow_none=True))
        object.__setattr__(self, "frames", check_integer(self.frames, "frames", 1, allow_none=True))
        object.__setattr__(self, "step", check_integer(self.step, "step", 1))
        if self.start is not None and self.start_time_s is not None:
            raise InvalidInputError(
                f"give start or start_time_s, not both (start={self.start}, "
                f"start_time_s={self.start_time_s})"
            )

    def describe(self) -> str:
        """Short text such as ``"start 10, every 2nd, 5 frames"``, for notes and messages."""
        parts = []
        if self.start is not None:
            parts.append(f"start {self.start}")
        if self.start_time_s is not None:
            parts.append(f"start at {self.start_time_s:g} s")
        if self.step != 1:
            parts.append(f"step {self.step}")
        parts.append("to the end" if self.frames is None else f"{self.frames} frames")
        return ", ".join(parts)

    def _is_first(self, index: int, time_s: float | None, source: str) -> bool:
        if self.start_time_s is not None:
            if time_s is None:
                raise InvalidInputError(
                    f"{source} has no frame times, so start_time_s cannot be used; select by start index"
                )
            return time_s >= self.start_time_s - TIME_TOLERANCE_S
        return index >= (self.start or 0)


def select(
    selection: FrameSelection, candidates: Iterable[tuple[int, float | None, T]], source: str,
) -> Iterator[T]:
    """Yield the items of `candidates` that `selection` keeps, lazily.

    Parameters
    ----------
    selection : FrameSelection
    candidates : iterable of (index, time_s, item)
        Every frame of the source in order, with its index and time (None when
        the source has no times); `item` is whatever the source decodes later,
        so frames that are skipped are never decoded.
    source : str
        The source's name, for messages.

    Yields
    ------
    item
        The selected items. The iteration over `candidates` stops right after
        the last selected one, so a video stops decoding there.

    Raises
    ------
    InvalidInputError
        If the selection keeps no frame at all (start past the end), with the
        number of frames and the last time that the source had.
    """
    taken = 0
    first_index = None
    seen, last_time = 0, None
    for index, time_s, item in candidates:
        seen, last_time = index + 1, time_s
        if first_index is None:
            if not selection._is_first(index, time_s, source):
                continue
            first_index = index
        if (index - first_index) % selection.step:
            continue
        yield item
        taken += 1
        if selection.frames is not None and taken >= selection.frames:
            return
    if taken == 0:
        end = f"{seen} frames" + ("" if last_time is None else f", the last at {last_time:.3f} s")
        raise InvalidInputError(
            f"the selection ({selection.describe()}) is past the end of {source}, which has {end}"
        )
