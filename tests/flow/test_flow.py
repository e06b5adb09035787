"""Tests of gapflyt.flow: backends, .flo I/O, colour coding and accuracy."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest
import skimage.color
import skimage.data

from gapflyt.errors import InvalidInputError, NoTextureError, UnknownBackendError
from gapflyt.flow import backends as flow_backends
from gapflyt.flow.accuracy import endpoint_error, flyingchairs_epe
from gapflyt.flow.backends import (
    DEFAULT_FLOW_METHOD,
    FLOW_METHODS,
    FlowBackend,
    available_methods,
    compute_flow,
    get_backend,
    register_backend,
    unregister_backend,
)
from gapflyt.flow.io import read_flo, write_flo
from gapflyt.viz.flow import flow_to_color, middlebury_color_wheel

BUILTIN_AVAILABLE = [m for m in FLOW_METHODS if m in available_methods()]
SHIFT_PX = (1.3, -0.7)  # (dx, dy)


@pytest.fixture(scope="module")
def textured_pair():
    """A 192x288 gray crop of astronaut and the same crop shifted by SHIFT_PX."""
    gray = np.round(skimage.color.rgb2gray(skimage.data.astronaut()) * 255).astype(np.uint8)
    warp = np.float32([[1, 0, SHIFT_PX[0]], [0, 1, SHIFT_PX[1]]])
    # Shift the whole photo, then crop, so the crop has no warp border.
    shifted = cv2.warpAffine(
        gray, warp, gray.shape[::-1], flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT
    )
    crop = np.s_[100:292, 100:388]
    return gray[crop].copy(), shifted[crop].copy()


@pytest.fixture
def user_backend_names():
    """Names registered during a test; unregistered afterwards."""
    names: list[str] = []
    yield names
    for name in names:
        try:
            unregister_backend(name)
        except UnknownBackendError:
            pass


class ConstantFlow(FlowBackend):
    name = "constant-test"

    def calc(self, gray0, gray1):
        flow = np.zeros(gray0.shape + (2,), np.float32)
        flow[..., 0] = 2.5
        return flow


# --- Middlebury .flo I/O ---------------------------------------------------


@pytest.mark.parametrize("shape", [(1, 1), (7, 13), (13, 7), (48, 64)])
def test_flo_round_trip(tmp_path, shape):
    rng = np.random.default_rng(1)
    flow = rng.normal(0, 5, shape + (2,)).astype(np.float32)
    flow[0, 0] = 1e10  # Middlebury unknown marker must survive
    path = tmp_path / "f.flo"
    write_flo(path, flow)
    assert path.stat().st_size == 12 + 8 * shape[0] * shape[1]
    back = read_flo(path)
    assert back.dtype == np.float32 and back.shape == shape + (2,)
    np.testing.assert_array_equal(back, flow)


def test_flo_layout_is_row_major_interleaved(tmp_path):
    flow = np.zeros((2, 3, 2), np.float32)
    flow[0, 1] = (5.0, -6.0)  # row 0, column 1
    write_flo(tmp_path / "f.flo", flow)
    raw = (tmp_path / "f.flo").read_bytes()
    assert raw[:4] == b"PIEH"
    assert np.frombuffer(raw, "<i4", 2, 4).tolist() == [3, 2]  # width, height
    assert np.frombuffer(raw, "<f4", offset=12)[2:4].tolist() == [5.0, -6.0]


def _header(width, height, magic=202021.25):
    return np.float32(magic).astype("<f4").tobytes() + np.array([width, height], "<i4").tobytes()


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (b"PIE", "truncated"),
        (_header(4, 3, magic=1.0) + bytes(96), "magic"),
        (_header(4, 3) + bytes(95), "truncated"),
        (_header(4, 3) + bytes(100), "longer"),
        (_header(-4, 3), "impossible size"),
        (_header(2_000_000_000, 2_000_000_000), "impossible size"),
        (_header(0, 3), "impossible size"),
    ],
)
def test_bad_flo_raises_naming_file(tmp_path, content, problem):
    path = tmp_path / "bad.flo"
    path.write_bytes(content)
    with pytest.raises(InvalidInputError, match=problem) as info:
        read_flo(path)
    assert "bad.flo" in str(info.value)


def test_missing_flo_raises(tmp_path):
    with pytest.raises(InvalidInputError, match="does not exist"):
        read_flo(tmp_path / "nope.flo")


@pytest.mark.parametrize("flow", [np.zeros((4, 4)), np.zeros((4, 4, 3)), np.zeros((0, 4, 2))])
def test_write_flo_rejects_bad_shape(tmp_path, flow):
    with pytest.raises(InvalidInputError, match="shape"):
        write_flo(tmp_path / "f.flo", flow)


# --- backends ---------------------------------------------------------------


def test_method_lists():
    assert DEFAULT_FLOW_METHOD == "dis-balanced"
    assert {"dis-ultrafast", "dis-fast", "dis-balanced", "dis-medium", "farneback", "deepflow", "rlof",
            "pcaflow", "tvl1"} <= set(FLOW_METHODS)
    assert DEFAULT_FLOW_METHOD in available_methods()
    assert set(BUILTIN_AVAILABLE) <= set(FLOW_METHODS)


@pytest.mark.slow
@pytest.mark.parametrize("method", BUILTIN_AVAILABLE)
def test_backend_recovers_subpixel_translation(textured_pair, method):
    image0, image1 = textured_pair
    flow = compute_flow(image0, image1, method=method)
    assert flow.dtype == np.float32 and flow.shape == image0.shape + (2,)
    assert np.all(np.isfinite(flow))
    median = np.median(flow[24:-24, 24:-24].reshape(-1, 2), axis=0)
    np.testing.assert_allclose(median, SHIFT_PX, atol=0.3, err_msg=method)


def test_rgb_and_float_inputs_match_gray(textured_pair):
    image0, image1 = textured_pair
    gray_flow = compute_flow(image0, image1)
    rgb0, rgb1 = (np.repeat(im[..., None], 3, axis=2) for im in (image0, image1))
    np.testing.assert_array_equal(compute_flow(rgb0, rgb1), gray_flow)
    np.testing.assert_array_equal(compute_flow(image0 / 255.0, image1 / 255.0), gray_flow)


def test_unknown_backend_lists_valid_names(textured_pair):
    with pytest.raises(UnknownBackendError, match="unknown flow method 'flownet9'") as info:
        compute_flow(*textured_pair, method="flownet9")
    for name in available_methods():
        assert name in str(info.value)


def test_non_backend_method_object_is_refused(textured_pair):
    with pytest.raises(UnknownBackendError, match="dis-medium"):
        compute_flow(*textured_pair, method=42)


def test_backend_missing_from_build_is_refused_by_name(monkeypatch, textured_pair):
    monkeypatch.setattr(flow_backends.DeepFlowBackend, "requires", "optflow.noSuchFunction")
    assert "deepflow" not in available_methods()
    with pytest.raises(UnknownBackendError, match="'deepflow' is unavailable in this OpenCV build"):
        compute_flow(*textured_pair, method="deepflow")


def test_different_sizes_raise(textured_pair):
    image0, image1 = textured_pair
    with pytest.raises(InvalidInputError, match="frame sizes differ"):
        compute_flow(image0, image1[:-1])


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ("nan", "NaN"),
        ("empty", "empty"),
        ("4d", "shape"),
        ("range", r"\[0, 1\]"),
        ("none", "None"),
    ],
)
def test_invalid_frames_raise(textured_pair, bad, message):
    image0 = textured_pair[0]
    if bad == "nan":
        frame = image0 / 255.0
        frame[5, 5] = np.nan
    elif bad == "empty":
        frame = np.zeros((0, 0), np.uint8)
    elif bad == "4d":
        frame = image0[None, ..., None]
    elif bad == "range":
        frame = image0.astype(np.float64)  # 0..255 floats, not 0..1
    else:
        frame = None
    with pytest.raises(InvalidInputError, match=message) as info:
        compute_flow(image0, frame)
    assert "image1" in str(info.value)


@pytest.mark.skipif("rlof" not in available_methods(), reason="rlof not in this OpenCV build")
def test_too_small_frames_refused_before_opencv():
    # OpenCV's dense RLOF hangs on frames this small; we must refuse them.
    # 20 x 100: too small, but within the aspect-ratio limit that is checked first.
    tiny = np.random.default_rng(0).integers(0, 256, (20, 100), dtype=np.uint8)
    with pytest.raises(InvalidInputError, match="at least 48 px"):
        compute_flow(tiny, tiny, method="rlof")


@pytest.mark.skipif("pcaflow" not in available_methods(), reason="pcaflow not in this build")
def test_pcaflow_refuses_textureless_frames():
    # OpenCV's PCA-Flow corrupts the heap when nothing can be tracked.
    flat = np.full((96, 128), 128, np.uint8)
    with pytest.raises(NoTextureError, match="texture"):
        compute_flow(flat, flat, method="pcaflow")


def test_register_backend(textured_pair, user_backend_names):
    user_backend_names.append("constant-test")
    register_backend("constant-test", ConstantFlow)
    assert "constant-test" in available_methods()
    flow = compute_flow(*textured_pair, method="constant-test")
    assert np.all(flow[..., 0] == 2.5) and np.all(flow[..., 1] == 0)

    with pytest.raises(InvalidInputError, match="already exists"):
        register_backend("constant-test", ConstantFlow)
    with pytest.raises(InvalidInputError, match="already exists"):
        register_backend("dis-medium", ConstantFlow)
    with pytest.raises(InvalidInputError, match="callable"):
        register_backend("other-test", "not a factory")

    # Replacing must take effect although the old instance is cached.
    class HalfFlow(ConstantFlow):
        def calc(self, gray0, gray1):
            return super().calc(gray0, gray1) / 2

    register_backend("constant-test", HalfFlow, replace=True)
    assert np.all(compute_flow(*textured_pair, method="constant-test")[..., 0] == 1.25)

    unregister_backend("constant-test")
    assert "constant-test" not in available_methods()
    with pytest.raises(UnknownBackendError):
        compute_flow(*textured_pair, method="constant-test")


def test_backend_objects_can_be_passed_directly(textured_pair):
    flow = compute_flow(*textured_pair, method=ConstantFlow())
    assert np.all(flow[..., 0] == 2.5)
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    np.testing.assert_allclose(
        compute_flow(*textured_pair, method=dis), compute_flow(*textured_pair, method="dis-medium"), atol=1e-4
    )


def test_backend_output_is_checked_and_made_finite(textured_pair):
    class NaNFlow(FlowBackend):
        name = "nan-test"

        def calc(self, gray0, gray1):
            flow = np.ones(gray0.shape + (2,), np.float64)
            flow[0, 0] = (np.nan, np.inf)
            return flow

    class WrongShape(FlowBackend):
        name = "wrong-shape-test"

        def calc(self, gray0, gray1):
            return np.zeros(gray0.shape, np.float32)

    flow = compute_flow(*textured_pair, method=NaNFlow())
    assert flow.dtype == np.float32 and np.all(np.isfinite(flow))
    assert flow[0, 0].tolist() == [0.0, 0.0] and flow[1, 1].tolist() == [1.0, 1.0]
    with pytest.raises(InvalidInputError, match="wrong-shape-test.*shape"):
        compute_flow(*textured_pair, method=WrongShape())
    with pytest.raises(NotImplementedError):
        FlowBackend().calc(*textured_pair)


def test_backends_are_cached_per_thread(textured_pair):
    main_instance = get_backend("dis-medium")
    assert get_backend("dis-medium") is main_instance
    seen = []
    worker = threading.Thread(target=lambda: seen.append(get_backend("dis-medium")))
    worker.start()
    worker.join()
    assert seen[0] is not main_instance

    serial = compute_flow(*textured_pair)
    with ThreadPoolExecutor(max_workers=2) as pool:
        parallel = list(pool.map(lambda _: compute_flow(*textured_pair), range(4)))
    for flow in parallel:
        np.testing.assert_array_equal(flow, serial)


# --- colour coding ----------------------------------------------------------


def test_color_wheel_is_middlebury():
    wheel = middlebury_color_wheel()
    assert wheel.shape == (55, 3) and wheel.dtype == np.uint8
    assert wheel[0].tolist() == [255, 0, 0]  # red
    assert wheel[15].tolist() == [255, 255, 0]  # yellow after RY=15
    assert wheel[21].tolist() == [0, 255, 0]  # green after YG=6
    assert wheel[25].tolist() == [0, 255, 255]  # cyan after GC=4
    assert wheel[36].tolist() == [0, 0, 255]  # blue after CB=11
    assert wheel[49].tolist() == [255, 0, 255]  # magenta after BM=13


def test_flow_to_color():
    flow = np.zeros((30, 40, 2), np.float32)
    rgb = flow_to_color(flow)
    assert rgb.shape == (30, 40, 3) and rgb.dtype == np.uint8
    assert rgb.min() >= 250  # zero flow is white

    flow[0, 0] = (3.0, 0.0)  # rightwards at full magnitude -> red
    flow[0, 1] = (1e10, 0.0)  # unknown -> black
    flow[0, 2] = (6.0, 0.0)  # beyond max_magnitude -> darkened red
    flow[0, 3] = (-3.0, 0.0)  # leftwards -> opposite hue, cyan-blue
    rgb = flow_to_color(flow, max_magnitude=3.0)
    red, green, blue = rgb[0, 0].tolist()
    assert red == 255 and green == 0 and blue <= 45  # hue 0 and 54 are both red
    assert rgb[0, 1].tolist() == [0, 0, 0]
    assert rgb[0, 2, 0] == 191 and rgb[0, 2, 1] == 0  # floor(0.75 * 255)
    red, green, blue = rgb[0, 3].tolist()
    assert red == 0 and green > 150 and blue == 255
    assert rgb[5, 5].tolist() == [255, 255, 255]

    with pytest.raises(InvalidInputError, match="shape"):
        flow_to_color(np.zeros((4, 4)))
    with pytest.raises(InvalidInputError, match="max_magnitude"):
        flow_to_color(flow, max_magnitude=0)


# --- accuracy ---------------------------------------------------------------


def test_endpoint_error():
    gt = np.zeros((4, 5, 2), np.float32)
    flow = np.zeros_like(gt)
    flow[..., 0] = 3.0
    flow[..., 1] = 4.0
    assert endpoint_error(flow, gt) == pytest.approx(5.0)

    gt[0, :] = 1e10  # unknown ground truth is ignored
    flow[0, :] = 1000.0
    assert endpoint_error(flow, gt) == pytest.approx(5.0)

    valid = np.zeros((4, 5), bool)
    valid[2, 2] = True
    flow[2, 2] = (0.0, 1.0)
    assert endpoint_error(flow, gt, valid=valid) == pytest.approx(1.0)

    with pytest.raises(InvalidInputError, match="shape"):
        endpoint_error(flow[:2], gt)
    with pytest.raises(InvalidInputError, match="no pixel"):
        endpoint_error(flow, np.full_like(gt, 1e10))


def test_flyingchairs_without_pairs_raises(tmp_path):
    with pytest.raises(InvalidInputError, match="no FlyingChairs pairs"):
        flyingchairs_epe(tmp_path)
    with pytest.raises(InvalidInputError, match="does not exist"):
        flyingchairs_epe(tmp_path / "missing")


def test_flyingchairs_epe_dis_medium(shared_data):
    rows = flyingchairs_epe(shared_data("data", "flyingchairs-samples"), methods=["dis-medium"])
    assert [row["pair"] for row in rows] == ["pair0", "pair1"]
    for row in rows:
        assert set(row) == {"method", "pair", "epe_px", "ms"}
        assert row["method"] == "dis-medium" and row["ms"] > 0
        assert row["epe_px"] < 2.5, row
