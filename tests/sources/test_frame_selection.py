"""FrameSelection: validation and the one function that applies it."""

import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.sources.selection import FrameSelection, select


def run(selection, n=10, dt=0.1, times=True):
    return list(select(selection, ((i, i * dt if times else None, i) for i in range(n)), "the test"))


@pytest.mark.parametrize("selection, expected", [
    (FrameSelection(), list(range(10))),
    (FrameSelection(start=3), [3, 4, 5, 6, 7, 8, 9]),
    (FrameSelection(start=3, frames=2), [3, 4]),
    (FrameSelection(start=1, step=3), [1, 4, 7]),
    (FrameSelection(start=1, step=3, frames=2), [1, 4]),
    (FrameSelection(start_time_s=0.45), [5, 6, 7, 8, 9]),
    (FrameSelection(start_time_s=0.3, step=2, frames=2), [3, 5]),
    (FrameSelection(start=9), [9]),
])
def test_selection_paths(selection, expected):
    assert run(selection) == expected


def test_selection_stops_reading_after_the_last_frame():
    pulled = []

    def candidates():
        for i in range(100):
            pulled.append(i)
            yield i, None, i

    assert list(select(FrameSelection(start=2, frames=3, step=2), candidates(), "x")) == [2, 4, 6]
    assert pulled[-1] == 6


@pytest.mark.parametrize("kwargs, field", [
    ({"start": -1}, "start"), ({"start": 1.5}, "start"), ({"frames": 0}, "frames"),
    ({"step": 0}, "step"), ({"start_time_s": -0.1}, "start_time_s"),
    ({"start_time_s": float("nan")}, "start_time_s"), ({"step": True}, "step"),
])
def test_selection_validation_names_the_field(kwargs, field):
    with pytest.raises(InvalidInputError, match=field):
        FrameSelection(**kwargs)


def test_start_and_start_time_are_exclusive():
    with pytest.raises(InvalidInputError, match="not both"):
        FrameSelection(start=1, start_time_s=0.5)


def test_start_past_the_end_is_an_error():
    with pytest.raises(InvalidInputError, match="past the end of the test, which has 10 frames"):
        run(FrameSelection(start=10))
    with pytest.raises(InvalidInputError, match=r"the last at 0\.900 s"):
        run(FrameSelection(start_time_s=5.0))


def test_start_time_needs_frame_times():
    with pytest.raises(InvalidInputError, match="no frame times"):
        run(FrameSelection(start_time_s=0.0), times=False)
