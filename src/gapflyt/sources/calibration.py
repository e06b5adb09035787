"""Camera calibration: intrinsics and lens distortion read from files or ``CameraInfo``, and undistortion.

Three file formats are read, all with :class:`cv2.FileStorage`:

- a ROS ``camera_info`` YAML (``camera_calibration_parsers``): ``image_width``,
  ``image_height``, ``camera_matrix.data``, ``distortion_model``,
  ``distortion_coefficients.data``;
- an OpenCV calibration YAML (``%YAML:1.0`` with ``!!opencv-matrix`` nodes):
  ``camera_matrix`` or ``K``, ``distortion_coefficients`` or ``D``,
  ``image_width`` / ``image_height``;
- a JSON file with the same keys (matrices as flat or nested lists, or as
  ``{"data": [...]}``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from gapflyt._shared.validation import check_choice
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera

__all__ = [
    "DISTORTION_MODELS", "CameraCalibration", "load_calibration", "calibration_from_camera_info",
]

#: Distortion models understood, by their ROS names: plumb_bob and
#: rational_polynomial are OpenCV's polynomial model (4, 5, 8, 12 or 14
#: coefficients), equidistant is OpenCV's fisheye model (4 coefficients).
DISTORTION_MODELS = ("plumb_bob", "rational_polynomial", "equidistant")

_POLYNOMIAL_COEFF_COUNTS = (0, 4, 5, 8, 12, 14)

#: Keys looked up in a calibration file, in order of preference.
_WIDTH_KEYS, _HEIGHT_KEYS = ("image_width", "width"), ("image_height", "height")
_K_KEYS = ("camera_matrix", "K", "k")
_D_KEYS = ("distortion_coefficients", "D", "d", "dist_coeffs")


def _readonly(values, shape) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(shape)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """Intrinsics and distortion of a real camera.

    Parameters
    ----------
    width, height : int
        Size of the images the calibration was made for, pixels.
    K : array_like, shape (3, 3)
        Intrinsic matrix (no skew).
    distortion : array_like, shape (n,)
        Distortion coefficients in OpenCV's order (k1, k2, p1, p2, k3, ...);
        empty or all zero for none.
    model : str
        One of :data:`DISTORTION_MODELS`.
    source : str
        Where it was read from (a file or a bag topic), for notes.
    """

    width: int
    height: int
    K: np.ndarray
    distortion: np.ndarray
    model: str = "plumb_bob"
    source: str = ""

    def __post_init__(self):
        camera = _pinhole_from(self.width, self.height, self.K)  # validates size and K
        object.__setattr__(self, "width", camera.width)
        object.__setattr__(self, "height", camera.height)
        object.__setattr__(self, "K", _readonly(camera.K, (3, 3)))
        check_choice(self.model, "distortion_model", DISTORTION_MODELS)
        dist = np.asarray(self.distortion, dtype=float).ravel()
        if not np.all(np.isfinite(dist)):
            raise InvalidInputError(f"distortion coefficients contain NaN or infinite values: {dist.tolist()}")
        counts = (0, 4) if self.model == "equidistant" else _POLYNOMIAL_COEFF_COUNTS
        if dist.size not in counts:
            raise InvalidInputError(
                f"the {self.model} distortion model takes {' or '.join(map(str, counts[1:]))} "
                f"coefficients, got {dist.size}")
        object.__setattr__(self, "distortion", _readonly(dist, (-1,)))

    @property
    def camera(self) -> PinholeCamera:
        """The pinhole camera of the undistorted images (same K)."""
        return _pinhole_from(self.width, self.height, self.K)

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.distortion != 0.0))

    def describe(self) -> str:
        """One line for notes: size, focal length, model and origin."""
        dist = f"{self.model} distortion" if self.has_distortion else "no distortion"
        origin = f" from {self.source}" if self.source else ""
        return (f"calibration{origin}: {self.width}x{self.height} px, fx {self.K[0, 0]:.1f} px, "
                f"fy {self.K[1, 1]:.1f} px, {dist}")

    def check_image_shape(self, shape, what: str = "the images") -> None:
        """Raise :class:`InvalidInputError` unless `shape` (H, W, ...) is the calibrated size."""
        h, w = int(shape[0]), int(shape[1])
        if (w, h) != (self.width, self.height):
            raise InvalidInputError(
                f"the calibration{' from ' + self.source if self.source else ''} is for "
                f"{self.width}x{self.height} images but {what} are {w}x{h} (width x height)")

    @cached_property
    def _maps(self) -> tuple[np.ndarray, np.ndarray]:
        size = (self.width, self.height)
        K = np.array(self.K)
        D = np.array(self.distortion)
        if self.model == "equidistant":
            return cv2.fisheye.initUndistortRectifyMap(K, D, np.eye(3), K, size, cv2.CV_16SC2)
        return cv2.initUndistortRectifyMap(K, D, None, K, size, cv2.CV_16SC2)

    def undistort(self, image: np.ndarray) -> np.ndarray:
        """The image a distortion-free camera with the same K would see.

        The remap tables are built once per calibration (bilinear
        interpolation, black outside the source image).

        Parameters
        ----------
        image : ndarray, shape (H, W) or (H, W, C)
            At the calibrated size.

        Returns
        -------
        ndarray, same shape and dtype
            `image` itself when there is no distortion.
        """
        self.check_image_shape(np.shape(image), "the image")
        if not self.has_distortion:
            return image
        map1, map2 = self._maps
        return cv2.remap(image, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def _pinhole_from(width, height, K) -> PinholeCamera:
    try:
        k = np.asarray(K, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"camera matrix K must be 3x3 numbers, got {K!r}") from exc
    if k.size != 9:
        raise InvalidInputError(f"camera matrix K must have 9 entries (3x3), got {k.size}")
    k = k.reshape(3, 3)
    if not np.all(np.isfinite(k)):
        raise InvalidInputError("camera matrix K contains NaN or infinite values")
    if not np.allclose(k[2], [0.0, 0.0, 1.0]) or k[0, 1] != 0.0 or k[1, 0] != 0.0:
        raise InvalidInputError(
            f"camera matrix K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got {k.tolist()}")
    return PinholeCamera(width, height, k[0, 0], k[1, 1], k[0, 2], k[1, 2])


def _node_numbers(node) -> list[float]:
    """All numbers under a FileStorage node: a scalar, a (nested) list, or a map with ``data``."""
    if node.isMap():
        return _node_numbers(node.getNode("data"))
    if node.isSeq():
        values: list[float] = []
        for i in range(node.size()):
            values.extend(_node_numbers(node.at(i)))
        return values
    if node.isInt() or node.isReal():
        return [node.real()]
    return []


def _first_node(fs, keys):
    for key in keys:
        node = fs.getNode(key)
        if not node.empty():
            return node
    return None


def _model_for(model: str, n_coeffs: int) -> str:
    """ROS model name from a file's ``distortion_model`` (may be absent in OpenCV files)."""
    model = (model or "").strip().lower()
    if model in ("fisheye", "equidistant"):
        return "equidistant"
    if not model:
        return "rational_polynomial" if n_coeffs > 5 else "plumb_bob"
    return model


def load_calibration(path) -> CameraCalibration:
    """Read a calibration file (ROS ``camera_info`` YAML, OpenCV YAML, or JSON).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    CameraCalibration

    Raises
    ------
    InvalidInputError
        If the file is missing or unparsable, lacks the image size or the
        camera matrix, or holds invalid values; the message names the key.
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"calibration file not found: {path}")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # OpenCV's parse errors arrive wrapped in a SystemError
        cause = exc.__cause__ or exc
        raise InvalidInputError(
            f"cannot parse the calibration file {path} as YAML or JSON: {getattr(cause, 'err', cause)}") from exc
    try:
        if not fs.isOpened():
            raise InvalidInputError(f"cannot parse the calibration file {path} as YAML or JSON")
        found = {}
        for field, keys in (("width", _WIDTH_KEYS), ("height", _HEIGHT_KEYS), ("K", _K_KEYS)):
            node = _first_node(fs, keys)
            values = [] if node is None else _node_numbers(node)
            if not values:
                raise InvalidInputError(f"the calibration file {path} has no {' or '.join(keys)}")
            found[field] = values
        d_node = _first_node(fs, _D_KEYS)
        dist = [] if d_node is None else _node_numbers(d_node)
        model_node = fs.getNode("distortion_model")
        model = "" if model_node.empty() else model_node.string()
    finally:
        fs.release()
    width, height = found["width"][0], found["height"][0]
    return CameraCalibration(
        width=int(width) if float(width).is_integer() else width,
        height=int(height) if float(height).is_integer() else height,
        K=found["K"], distortion=dist, model=_model_for(model, len(dist)), source=str(path),
    )


def calibration_from_camera_info(msg, source: str = "") -> CameraCalibration:
    """Calibration from a ``sensor_msgs/CameraInfo`` message (ROS 1 or ROS 2 field names).

    Raises
    ------
    InvalidInputError
        If K is all zero (an uncalibrated camera) or otherwise invalid.
    """
    K = np.asarray(getattr(msg, "k", None) if hasattr(msg, "k") else msg.K, dtype=float)
    D = np.asarray(getattr(msg, "d", None) if hasattr(msg, "d") else msg.D, dtype=float)
    where = f" on {source}" if source else ""
    if not np.any(K):
        raise InvalidInputError(f"the camera_info{where} has an all-zero K: the camera is not calibrated")
    return CameraCalibration(
        width=int(msg.width), height=int(msg.height), K=K, distortion=D,
        model=_model_for(msg.distortion_model, D.size), source=source,
    )
