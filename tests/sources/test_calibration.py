"""Calibration files in the ROS and OpenCV formats, and undistortion checked against OpenCV."""

import json

import cv2
import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera
from gapflyt.sources import CameraCalibration, FrameSelection, load_calibration, open_source
from gapflyt.sources.video import write_video

K = np.array([[300.0, 0.0, 159.5], [0.0, 310.0, 119.5], [0.0, 0.0, 1.0]])
D = np.array([-0.28, 0.09, 0.0008, -0.0005, -0.01])
W, H = 320, 240

ROS_YAML = """image_width: 320
image_height: 240
camera_name: bebop_front
camera_matrix:
  rows: 3
  cols: 3
  data: [300.0, 0.0, 159.5, 0.0, 310.0, 119.5, 0.0, 0.0, 1.0]
distortion_model: {model}
distortion_coefficients:
  rows: 1
  cols: {n}
  data: [{coeffs}]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [300.0, 0.0, 159.5, 0.0, 0.0, 310.0, 119.5, 0.0, 0.0, 0.0, 1.0, 0.0]
"""


def ros_yaml(path, coeffs=D, model="plumb_bob"):
    path.write_text(ROS_YAML.format(model=model, n=len(coeffs), coeffs=", ".join(map(str, coeffs))))
    return path


def opencv_yaml(path, k_key="camera_matrix", d_key="distortion_coefficients"):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", W)
    fs.write("image_height", H)
    fs.write(k_key, K)
    fs.write(d_key, D.reshape(1, -1))
    fs.release()
    return path


def check(cal, model="plumb_bob"):
    assert (cal.width, cal.height, cal.model) == (W, H, model)
    np.testing.assert_allclose(cal.K, K)
    assert cal.camera == PinholeCamera(W, H, 300.0, 310.0, 159.5, 119.5)


def test_ros_camera_info_yaml(tmp_path):
    cal = load_calibration(ros_yaml(tmp_path / "ost.yaml"))
    check(cal)
    np.testing.assert_allclose(cal.distortion, D)
    assert "ost.yaml" in cal.describe()


@pytest.mark.parametrize("keys", [("camera_matrix", "distortion_coefficients"), ("K", "D")])
@pytest.mark.parametrize("header", ["as written", "%YAML:1.0"])
def test_opencv_yaml(tmp_path, keys, header):
    path = opencv_yaml(tmp_path / "calib.yml", *keys)
    text = path.read_text()
    assert "!!opencv-matrix" in text
    if header != "as written":  # the header of files from OpenCV 3 and older
        path.write_text(header + "\n" + text.split("\n", 1)[1])
    cal = load_calibration(path)
    check(cal)
    np.testing.assert_allclose(cal.distortion, D)


@pytest.mark.parametrize("matrix", [K.tolist(), K.ravel().tolist(), {"rows": 3, "cols": 3, "data": K.ravel().tolist()}])
def test_json(tmp_path, matrix):
    path = tmp_path / "calib.json"
    path.write_text(json.dumps({"image_width": W, "image_height": H, "camera_matrix": matrix,
                                "distortion_coefficients": D.tolist()}))
    check(load_calibration(path))


def test_fisheye_and_rational_models(tmp_path):
    fish = load_calibration(ros_yaml(tmp_path / "f.yaml", [0.01, -0.002, 0.0003, 0.0], "equidistant"))
    check(fish, "equidistant")
    out = fish.undistort(np.full((H, W), 128, np.uint8))
    assert out.shape == (H, W)
    rational = load_calibration(ros_yaml(tmp_path / "r.yaml", [0.1, 0.01, 0, 0, 0, 0.001, 0, 0],
                                         "rational_polynomial"))
    assert rational.distortion.size == 8


@pytest.mark.parametrize("text, message", [
    ("image_width: 320\nimage_height: 240\n", "no camera_matrix or K"),
    ("image_height: 240\ncamera_matrix: [300, 0, 159.5, 0, 300, 119.5, 0, 0, 1]\n", "no image_width"),
    ("image_width: 320\nimage_height: 240\ncamera_matrix: [300, 1, 159.5, 0, 300, 119.5, 0, 0, 1]\n",
     "no skew"),
    ("image_width: 320\nimage_height: 240\ncamera_matrix: [1, 2, 3]\n", "9 entries"),
    ("image_width: 320\nimage_height: 240\ncamera_matrix: [300, 0, 159.5, 0, 300, 119.5, 0, 0, 1]\n"
     "distortion_coefficients: [0.1, 0.2, 0.3]\n", "takes 4 or 5 or 8 or 12 or 14 coefficients, got 3"),
    ("image_width: 320\nimage_height: 240\ncamera_matrix: [300, 0, 159.5, 0, 300, 119.5, 0, 0, 1]\n"
     "distortion_model: kannala\n", "distortion_model must be one of"),
    ("image_width: -3\nimage_height: 240\ncamera_matrix: [300, 0, 159.5, 0, 300, 119.5, 0, 0, 1]\n", "width"),
    ("{{{ not yaml", "cannot parse"),
])
def test_bad_files(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InvalidInputError, match=message):
        load_calibration(path)


def test_missing_file(tmp_path):
    with pytest.raises(InvalidInputError, match="calibration file not found"):
        load_calibration(tmp_path / "nope.yaml")


def checkerboard(square_px=20):
    rows, cols = np.indices((H, W))
    return np.where(((rows // square_px) + (cols // square_px)) % 2 == 0, 230, 25).astype(np.uint8)


def distort(ideal, K, D):
    """What a camera with distortion D sees of the ideal (pinhole) image: sample it at the undistorted points."""
    cols, rows = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    pts = np.stack([cols.ravel(), rows.ravel()], axis=1).reshape(-1, 1, 2)
    ideal_pts = cv2.undistortPoints(pts, K, D, P=K).reshape(H, W, 2)
    return cv2.remap(ideal, ideal_pts[..., 0].astype(np.float32), ideal_pts[..., 1].astype(np.float32),
                     cv2.INTER_LINEAR)


def test_undistortion_matches_opencv_and_straightens_the_board():
    cal = CameraCalibration(W, H, K, D)
    ideal = checkerboard()
    seen = distort(ideal, K, D)
    ours = cal.undistort(seen)
    reference = cv2.undistort(seen, K, D)
    inner = (slice(30, H - 30), slice(40, W - 40))
    assert np.abs(ours[inner].astype(int) - reference[inner]).max() <= 2
    # Straight again: the undistorted image is close to the ideal board, the distorted one is not.
    err_before = np.abs(seen[inner].astype(int) - ideal[inner]).mean()
    err_after = np.abs(ours[inner].astype(int) - ideal[inner]).mean()
    assert err_after < 0.25 * err_before  # what is left is the blur of two interpolations
    rgb = np.dstack([seen] * 3)
    np.testing.assert_array_equal(cal.undistort(rgb)[..., 1], ours)


def test_no_distortion_is_the_identity():
    cal = CameraCalibration(W, H, K, np.zeros(5))
    image = checkerboard()
    assert cal.undistort(image) is image and not cal.has_distortion


def test_size_mismatch_with_a_video_and_with_files(tmp_path, textures):
    path = ros_yaml(tmp_path / "cam.yaml")
    clip = write_video(tmp_path / "clip.mp4", textures[:3], 10.0)
    with pytest.raises(InvalidInputError, match=r"is for 320x240 images but the frames of .*clip.mp4 are 64x48"):
        open_source(clip, calibration=path)
    cv2.imwrite(str(tmp_path / "f1.png"), textures[0])
    source = open_source(tmp_path / "f1.png", calibration=path, selection=FrameSelection(frames=1))
    with pytest.raises(InvalidInputError, match="is for 320x240 images"):
        list(source)
