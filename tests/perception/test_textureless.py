"""Blank far sides joined to their opening (``perception.textureless``)."""

import numpy as np

from gapflyt.perception.textureless import blank_pixels, extend_into_textureless, untrusted_flow


def _disk(shape, centre, radius):
    ys, xs = np.mgrid[: shape[0], : shape[1]]
    return (xs - centre[0]) ** 2 + (ys - centre[1]) ** 2 <= radius**2


def test_the_enclosed_blank_far_side_joins_but_a_thin_blank_strip_of_wall_does_not():
    """The far side seen through the gap is a solid blank region; a strip of weak wall texture
    narrower than the texture window, and the blank speck of wall it leads to, stay out."""
    shape = (96, 144)
    far_side = _disk(shape, (60, 48), 20)
    untrusted = far_side.copy()
    untrusted[47:49, 80:120] = True  # a 2 px blank strip of wall, from the far side ...
    untrusted[40:56, 118:134] = True  # ... to a blank speck of the wall
    opening = _disk(shape, (60, 48), 10)  # what the flow found: the far side's core
    grown = extend_into_textureless(opening, untrusted, max_area=0.6 * shape[0] * shape[1])
    assert grown[far_side].mean() > 0.97
    assert not grown[:, 84:].any()


def _textured_wall_with_blank_far_side(shape=(192, 288), centre=(144, 96), radius=40, seed=3):
    """Gray uint8: strong random texture around a blank (flat, faintly noisy) disk, and the disk."""
    rng = np.random.default_rng(seed)
    wall = rng.integers(0, 256, size=shape).astype(np.float32)
    far_side = _disk(shape, centre, radius)
    image = np.where(far_side, 128.0 + rng.normal(0.0, 0.3, size=shape), wall)
    return np.clip(np.round(image), 0, 255).astype(np.uint8), far_side


def test_blank_pixels_reach_nearer_the_edge_of_a_blank_far_side_than_the_windowed_texture():
    gray, far_side = _textured_wall_with_blank_far_side()
    diag = float(np.hypot(*gray.shape))
    windowed = untrusted_flow(gray, diag)
    own = blank_pixels(gray)
    # Both see the far side only: the wall's random texture is never blank.
    assert not windowed[~far_side].any() and not own[~far_side].any()
    # The windowed measure stops a window's radius short of the edge; the own-scale one about 2 px short.
    assert own[far_side].mean() > windowed[far_side].mean() + 0.05
    edge_band = far_side & ~_disk(gray.shape, (144, 96), 35)
    assert own[edge_band].mean() > windowed[edge_band].mean() + 0.3


def test_a_joined_blank_far_side_is_grown_to_its_edge_through_its_blank_pixels():
    """What the flow found (the core) joins the blank far side; with the reference given, the far side
    reaches to about 2 px of its true edge, without crossing into the textured wall."""
    gray, far_side = _textured_wall_with_blank_far_side()
    untrusted = untrusted_flow(gray, float(np.hypot(*gray.shape)))
    opening = _disk(gray.shape, (144, 96), 20)
    max_area = 0.6 * gray.size
    without = extend_into_textureless(opening, untrusted, max_area)
    with_gray = extend_into_textureless(opening, untrusted, max_area, gray=gray)
    assert with_gray[far_side].mean() > without[far_side].mean() + 0.05
    assert with_gray[far_side & _disk(gray.shape, (144, 96), 37)].all()
    assert not with_gray[~far_side].any()
    # A far side that does not qualify (the opening lies beside it) is not grown either.
    beside = _disk(gray.shape, (40, 40), 12)
    assert np.array_equal(extend_into_textureless(beside, untrusted, max_area, gray=gray), beside)
