"""Gap shapes and textures of gapflyt.sim."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from gapflyt.errors import InvalidInputError
from gapflyt.sim.shapes import GAP_SHAPES, HELD_OUT_SHAPES, SLOT_ASPECT, make_gap_shape
from gapflyt.sim.textures import (
    HELD_OUT_TEXTURES,
    LOW_SIGNAL_TEXTURES,
    RANDOM_SCENE_TEXTURES,
    TEXTURES,
    TUNING_TEXTURES,
    load_texture,
)

sizes = st.floats(min_value=0.05, max_value=3.0, allow_nan=False)


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(name=st.sampled_from(GAP_SHAPES), width=sizes, height=sizes, seed=st.integers(0, 2**31 - 1))
def test_every_shape_is_valid_and_fits_its_box(name, width, height, seed):
    poly = make_gap_shape(name, width, height, rng=seed)
    assert isinstance(poly, Polygon)
    assert poly.is_valid and poly.exterior.is_simple
    assert poly.area > 0
    assert poly.exterior.is_ccw
    minx, miny, maxx, maxy = poly.bounds
    tol = 1e-9 * max(width, height)
    assert -width / 2 - tol <= minx and maxx <= width / 2 + tol
    assert -height / 2 - tol <= miny and maxy <= height / 2 + tol
    # The shape fills its box (square and circle use the smaller side).
    side_w = min(width, height) if name in ("square", "circle") else width
    side_h = min(width, height) if name in ("square", "circle") else height
    assert maxx - minx == pytest.approx(side_w, rel=1e-6)
    assert maxy - miny == pytest.approx(side_h, rel=1e-6)
    assert abs((minx + maxx) / 2) < 1e-9 + tol and abs((miny + maxy) / 2) < 1e-9 + tol


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(GAP_SHAPES), width=sizes, height=sizes,
       rotation=st.floats(-180, 180, allow_nan=False))
def test_rotated_shapes_stay_valid_and_keep_area(name, width, height, rotation):
    plain = make_gap_shape(name, width, height, rng=1)
    rotated = make_gap_shape(name, width, height, rng=1, rotation_deg=rotation)
    assert rotated.is_valid and rotated.exterior.is_simple
    assert rotated.area == pytest.approx(plain.area, rel=1e-9)
    radius = math.hypot(width, height) / 2
    assert np.all(np.hypot(*np.asarray(rotated.exterior.coords).T) <= radius * (1 + 1e-9))


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**63 - 1))
def test_random_blob_is_valid_for_any_seed(seed):
    blob = make_gap_shape("blob", 1.0, 0.6, rng=np.random.default_rng(seed))
    assert blob.is_valid and blob.exterior.is_simple and blob.area > 0.1


def test_blob_is_reproducible_and_seed_dependent():
    a = make_gap_shape("blob", 1.0, 1.0, rng=3)
    assert a.equals(make_gap_shape("blob", 1.0, 1.0, rng=3))
    assert not a.equals(make_gap_shape("blob", 1.0, 1.0, rng=4))


def test_shape_names_are_normalised():
    assert make_gap_shape("L_Shape", 1, 1).equals(make_gap_shape("l-shape", 1, 1))


def test_unknown_shape_lists_valid_names():
    with pytest.raises(InvalidInputError, match="valid shapes: rectangle"):
        make_gap_shape("pentagram", 1.0, 1.0)


@pytest.mark.parametrize("width, height", [(0, 1), (1, -1), (math.nan, 1), (1, math.inf)])
def test_bad_shape_size(width, height):
    with pytest.raises(InvalidInputError, match="width_m|height_m"):
        make_gap_shape("rectangle", width, height)


@pytest.mark.slow
def test_every_texture_loads():
    for name in TEXTURES:
        tex = load_texture(name, rng=1)
        assert tex.image.dtype == np.float32 and tex.image.ndim == 3 and tex.image.shape[2] == 3
        assert min(tex.image.shape[:2]) >= 1024
        assert 0.0 <= tex.image.min() and tex.image.max() <= 1.0
        assert tex.metres_per_texel > 0 and tex.name == name
        contrast = tex.image.std()
        assert contrast < 0.06 if name in LOW_SIGNAL_TEXTURES else contrast > 0.04, name
    assert load_texture("dark", rng=1).image.mean() < 0.12


@pytest.mark.slow
def test_procedural_textures_are_seeded():
    a, b, c = load_texture("newsprint", 1), load_texture("newsprint", 1), load_texture("newsprint", 2)
    assert np.array_equal(a.image, b.image)
    assert not np.array_equal(a.image, c.image)
    assert a.to_dict() == {"name": "newsprint", "seed": 1, "metres_per_texel": a.metres_per_texel}


def test_unknown_texture_lists_valid_names():
    with pytest.raises(InvalidInputError, match="valid textures: newsprint"):
        load_texture("marble")


def test_texture_split_is_disjoint_and_keeps_the_tuning_list():
    # The default benchmark's draws depend on this exact tuple: changing it changes every default scene.
    assert RANDOM_SCENE_TEXTURES == TUNING_TEXTURES == (
        "newsprint", "noise", "brick", "grass", "gravel", "coffee", "astronaut", "camera", "rocket", "chelsea",
        "hubble_deep_field", "text", "moon", "page", "coins", "immunohistochemistry")
    groups = [set(TUNING_TEXTURES), set(HELD_OUT_TEXTURES), set(LOW_SIGNAL_TEXTURES)]
    assert sum(len(g) for g in groups) == len(set.union(*groups))
    assert set.union(*groups) == set(TEXTURES)


@pytest.mark.parametrize("name", HELD_OUT_SHAPES)
def test_held_out_shapes_fit_their_box_and_are_not_default(name):
    poly = make_gap_shape(name, 1.0, 0.8)
    assert poly.is_valid and poly.area > 0 and name not in GAP_SHAPES
    lo_u, lo_v, hi_u, hi_v = poly.bounds
    expected_h = min(0.8, SLOT_ASPECT) if name == "slot" else 0.8
    assert np.allclose([hi_u - lo_u, hi_v - lo_v], [1.0, expected_h], atol=1e-9)
    assert np.allclose([lo_u + hi_u, lo_v + hi_v], 0.0, atol=1e-9)
    if name != "slot":  # crescent and U are non-convex: well below their convex hull
        assert poly.area < 0.85 * poly.convex_hull.area
