"""Blank far sides joined to their opening (``perception.textureless``)."""

import numpy as np

from gapflyt.perception.textureless import extend_into_textureless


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
