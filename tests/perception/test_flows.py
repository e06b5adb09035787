"""Chained scan flows: the order of the chain, composition of flows, and chained against direct flow."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gapflyt.perception.flows import chain_order, compose_flows, dominant_shifts, scan_flows


def _texture(h, w, seed=0):
    rng = np.random.default_rng(seed)
    import cv2

    noise = rng.random((h // 4, w // 4)).astype(np.float32)
    return (cv2.resize(noise, (w, h), interpolation=cv2.INTER_CUBIC).clip(0, 1) * 255).astype(np.uint8)


@settings(max_examples=30, deadline=None)
@given(st.permutations(list(range(6))), st.floats(0.0, 2 * np.pi))
def test_chain_order_does_not_depend_on_the_order_given(order, angle):
    steps = np.array([-2, -1, 1, 2, 3, 4], float)  # the reference between the 2nd and 3rd frames
    direction = np.array([np.cos(angle), np.sin(angle)])
    shifts = steps[:, None] * 10.0 * direction
    chain = chain_order(shifts, min_shift_px=5.0)
    expected = {-2: -1, -1: None, 1: None, 2: 1, 3: 2, 4: 3}  # step -> step it chains through (None: the reference)
    index = {s: k for k, s in enumerate(steps)}
    for s, via in expected.items():
        assert chain[index[s]] == (-1 if via is None else index[via])
    permuted = chain_order(shifts[list(order)], min_shift_px=5.0)
    for new_k, old_k in enumerate(order):
        via = chain[old_k]
        assert permuted[new_k] == (-1 if via < 0 else list(order).index(via))


def test_small_shifts_are_not_chained():
    shifts = np.array([[1.0, 0.0], [2.0, 0.0]])
    assert chain_order(shifts, min_shift_px=5.0) == [-1, -1]


@settings(max_examples=20, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5))
def test_composing_constant_flows_adds_them(ax, ay, bx, by):
    a = np.dstack([np.full((20, 30), ax), np.full((20, 30), ay)]).astype(np.float32)
    b = np.dstack([np.full((20, 30), bx), np.full((20, 30), by)]).astype(np.float32)
    assert np.allclose(compose_flows(a, b), a + b, atol=1e-5)


def test_composition_follows_the_first_flow():
    """second is read where first lands: an affine second flow gives first + second(x + first)."""
    h, w = 40, 60
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    first = np.dstack([np.full((h, w), 3.0), np.full((h, w), -2.0)]).astype(np.float32)
    second = np.dstack([0.05 * xs, 0.02 * ys]).astype(np.float32)
    expected = first + np.dstack([0.05 * (xs + 3.0), 0.02 * (ys - 2.0)])
    inner = (slice(4, -4), slice(6, -6))
    assert np.allclose(compose_flows(first, second)[inner], expected[inner], atol=1e-4)


def test_dominant_shifts_and_chained_flow_of_a_translated_texture():
    big = _texture(200, 300)
    ref = big[20:164, 20:236]
    frames = [big[20:164, 20 + s:236 + s] for s in (8, 16, 24, 32)]  # content moves left by s
    shifts = dominant_shifts(ref, frames)
    # Measured on copies of a short side of 96 px: good to a couple of pixels, enough to order the frames.
    assert shifts[:, 0] == pytest.approx([-8, -16, -24, -32], abs=2.0)
    assert np.abs(shifts[:, 1]).max() < 2.0
    chained = scan_flows(ref, frames, flow="dis-balanced", max_workers=1, chain=True)
    for s, f in zip((8, 16, 24, 32), chained):
        inner = f[10:-10, 10:-50]
        assert np.median(inner[..., 0]) == pytest.approx(-s, abs=0.3)
        assert np.median(np.abs(inner[..., 1])) < 0.3
