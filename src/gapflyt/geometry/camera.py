"""Pinhole camera and camera pose.

Conventions
-----------
World frame W: right-handed, metres, z up. Camera frame: OpenCV (x right,
y down, z forward). A :class:`Pose` stores the camera position in W and the
camera-to-world rotation ``R_wc`` whose columns are the camera axes expressed
in world coordinates, so a world point ``X_w`` has camera coordinates
``R_wc.T @ (X_w - position)``.

Pixel coordinates follow OpenCV: the centre of pixel ``(col, row)`` is at
``(x, y) = (col, row)``, so the image spans ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gapflyt.constants import CAMERA_HFOV_DEG, IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX
from gapflyt.errors import InvalidInputError

#: Tolerance on ``R.T @ R - I`` (max abs entry) for a rotation to be accepted.
ORTHONORMAL_TOL = 1e-6

#: Base camera-to-world rotation of a camera looking along world +y with image
#: x along world +x and image y along world -z (columns: camera x, y, z axes).
R_WC_FORWARD = np.array(
    [[1.0, 0.0, 0.0],
     [0.0, 0.0, 1.0],
     [0.0, -1.0, 0.0]]
)


def _finite_vector(value, name: str, length: int = 3) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be {length} numbers, got {value!r}") from exc
    if arr.shape != (length,):
        raise InvalidInputError(f"{name} must have shape ({length},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or infinite values: {arr.tolist()}")
    return arr


def check_rotation(rotation, name: str = "rotation") -> np.ndarray:
    """Return `rotation` as a (3, 3) float array, or raise if it is not a proper rotation.

    Raises
    ------
    InvalidInputError
        If the matrix is not 3x3, not finite, not orthonormal within
        ``ORTHONORMAL_TOL`` or has determinant -1 (a reflection).
    """
    try:
        rot = np.asarray(rotation, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a 3x3 matrix, got {rotation!r}") from exc
    if rot.shape != (3, 3):
        raise InvalidInputError(f"{name} must have shape (3, 3), got shape {rot.shape}")
    if not np.all(np.isfinite(rot)):
        raise InvalidInputError(f"{name} contains NaN or infinite values")
    err = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    if err > ORTHONORMAL_TOL:
        raise InvalidInputError(
            f"{name} is not orthonormal (max |R^T R - I| = {err:.3g} > {ORTHONORMAL_TOL:g})"
        )
    if np.linalg.det(rot) < 0:
        raise InvalidInputError(f"{name} has determinant -1: it is a reflection, not a rotation")
    return rot


def rotation_about_axis(axis, angle_deg: float) -> np.ndarray:
    """Rotation matrix (3, 3) of `angle_deg` degrees about `axis` (right-hand rule)."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    a = math.radians(angle_deg)
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(a) * k + (1.0 - math.cos(a)) * (k @ k)


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=float)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class Pose:
    """Camera pose in the world frame.

    Parameters
    ----------
    position : array_like, shape (3,)
        Camera centre in world coordinates, metres.
    rotation : array_like, shape (3, 3)
        Camera-to-world rotation ``R_wc``; columns are the camera x (right),
        y (down) and z (forward) axes in world coordinates.
    """

    position: np.ndarray
    rotation: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "position", _readonly(_finite_vector(self.position, "position")))
        object.__setattr__(self, "rotation", _readonly(check_rotation(self.rotation, "rotation")))

    @classmethod
    def looking_forward(
        cls, position=(0.0, 0.0, 0.0), roll_deg: float = 0.0, pitch_deg: float = 0.0,
        yaw_deg: float = 0.0,
    ) -> "Pose":
        """Camera at `position` looking along world +y (image x → +x, image y → -z).

        The optional body rotations are applied about world axes in the order
        roll, then pitch, then yaw (``R = Rz(yaw) Rx(pitch) Ry(roll) R0``):
        yaw about +z (positive turns the view towards -x, i.e. left), pitch
        about +x (positive tilts the view up), roll about the viewing axis +y
        (positive rolls the right side down).

        Parameters
        ----------
        position : array_like, shape (3,)
            Camera centre, metres.
        roll_deg, pitch_deg, yaw_deg : float
            Body rotations, degrees.
        """
        for name, val in (("roll_deg", roll_deg), ("pitch_deg", pitch_deg), ("yaw_deg", yaw_deg)):
            if not np.isfinite(val):
                raise InvalidInputError(f"{name} must be finite, got {val!r}")
        rot = (
            rotation_about_axis((0, 0, 1), yaw_deg)
            @ rotation_about_axis((1, 0, 0), pitch_deg)
            @ rotation_about_axis((0, 1, 0), roll_deg)
            @ R_WC_FORWARD
        )
        return cls(position, rot)

    def translated(self, delta) -> "Pose":
        """Same orientation, position moved by `delta` (3,) metres in the world frame."""
        return Pose(self.position + _finite_vector(delta, "delta"), self.rotation)

    def world_to_camera(self, points_world) -> np.ndarray:
        """Camera coordinates (N, 3) of world points (N, 3)."""
        pts = np.asarray(points_world, dtype=float).reshape(-1, 3)
        return (pts - self.position) @ self.rotation

    def camera_to_world(self, points_camera) -> np.ndarray:
        """World coordinates (N, 3) of camera-frame points (N, 3)."""
        pts = np.asarray(points_camera, dtype=float).reshape(-1, 3)
        return pts @ self.rotation.T + self.position

    def to_dict(self) -> dict:
        """JSON-ready dict: position and rotation as nested lists."""
        return {"position": self.position.tolist(), "rotation": self.rotation.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> "Pose":
        """Inverse of :meth:`to_dict`; :class:`InvalidInputError` when a key is missing."""
        try:
            return cls(data["position"], data["rotation"])
        except (KeyError, TypeError) as exc:
            raise InvalidInputError(f"pose dict needs 'position' and 'rotation': {exc}") from exc

    def __eq__(self, other):
        if not isinstance(other, Pose):
            return NotImplemented
        return bool(
            np.array_equal(self.position, other.position)
            and np.array_equal(self.rotation, other.rotation)
        )

    __hash__ = None

    def __repr__(self):
        return f"Pose(position={self.position.tolist()}, rotation={self.rotation.round(6).tolist()})"


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise InvalidInputError(f"{name} must be a positive integer, got {value!r}")
    if value < 1:
        raise InvalidInputError(f"{name} must be a positive integer (pixels), got {value}")
    return int(value)


@dataclass(frozen=True)
class PinholeCamera:
    """Ideal pinhole camera (no distortion).

    Parameters
    ----------
    width, height : int
        Image size, pixels.
    fx, fy : float
        Focal lengths, pixels.
    cx, cy : float
        Principal point, pixels (pixel centres at integer coordinates).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self):
        object.__setattr__(self, "width", _positive_int(self.width, "width"))
        object.__setattr__(self, "height", _positive_int(self.height, "height"))
        for name in ("fx", "fy", "cx", "cy"):
            val = getattr(self, name)
            try:
                val = float(val)
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(f"{name} must be a number, got {val!r}") from exc
            if not math.isfinite(val):
                raise InvalidInputError(f"{name} must be finite, got {val!r}")
            if name in ("fx", "fy") and val <= 0:
                raise InvalidInputError(f"{name} must be positive (pixels), got {val}")
            object.__setattr__(self, name, val)

    @classmethod
    def from_hfov(cls, width: int = IMAGE_WIDTH_PX, height: int = IMAGE_HEIGHT_PX,
                  hfov_deg: float = CAMERA_HFOV_DEG) -> "PinholeCamera":
        """Camera with square pixels, centred principal point and horizontal field of view `hfov_deg`.

        Parameters
        ----------
        width, height : int
            Image size, pixels (> 0); default :data:`gapflyt.constants.IMAGE_WIDTH_PX`
            × :data:`gapflyt.constants.IMAGE_HEIGHT_PX`.
        hfov_deg : float
            Horizontal field of view, degrees, in (0, 180).

        Returns
        -------
        PinholeCamera
        """
        width = _positive_int(width, "width")
        height = _positive_int(height, "height")
        if not (np.isfinite(hfov_deg) and 0.0 < hfov_deg < 180.0):
            raise InvalidInputError(f"hfov_deg must be in (0, 180) degrees, got {hfov_deg!r}")
        f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix, shape (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)``."""
        return (self.height, self.width)

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view, degrees."""
        return math.degrees(2.0 * math.atan(0.5 * self.width / self.fx))

    def scaled(self, width: int, height: int) -> "PinholeCamera":
        """Same field of view at another resolution (the image rectangle is rescaled)."""
        width = _positive_int(width, "width")
        height = _positive_int(height, "height")
        sx, sy = width / self.width, height / self.height
        # Scale the image rectangle [-0.5, W - 0.5], not pixel centres.
        return PinholeCamera(
            width, height, self.fx * sx, self.fy * sy,
            (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5,
        )

    def project(self, points_world, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Project world points into the image.

        Parameters
        ----------
        points_world : array_like, shape (N, 3) or (3,)
            Points in world coordinates, metres.
        pose : Pose

        Returns
        -------
        pixels : ndarray, shape (N, 2)
            ``(x, y)`` pixel coordinates; NaN for points at or behind the camera.
        depth : ndarray, shape (N,)
            Camera z of each point, metres (negative behind the camera).
        """
        if not isinstance(pose, Pose):
            raise InvalidInputError(f"pose must be a Pose, got {type(pose).__name__}")
        pts = np.asarray(points_world, dtype=float)
        if pts.ndim == 1:
            pts = pts.reshape(1, -1)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InvalidInputError(f"points_world must have shape (N, 3), got {np.shape(points_world)}")
        pc = pose.world_to_camera(pts)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = self.fx * pc[:, 0] / z + self.cx
            y = self.fy * pc[:, 1] / z + self.cy
        pix = np.stack([x, y], axis=1)
        pix[z <= 0] = np.nan
        return pix, z

    def backproject(self, pixels, depth, pose: Pose) -> np.ndarray:
        """World points (N, 3) seen at `pixels` (N, 2) with camera z `depth` (N,) metres."""
        pix = np.asarray(pixels, dtype=float).reshape(-1, 2)
        z = np.broadcast_to(np.asarray(depth, dtype=float), (pix.shape[0],))
        pc = np.stack(
            [(pix[:, 0] - self.cx) / self.fx * z, (pix[:, 1] - self.cy) / self.fy * z, z], axis=1
        )
        return pose.camera_to_world(pc)

    def to_dict(self) -> dict:
        """JSON-ready dict of the intrinsics."""
        return {k: getattr(self, k) for k in ("width", "height", "fx", "fy", "cx", "cy")}

    @classmethod
    def from_dict(cls, data: dict) -> "PinholeCamera":
        """Inverse of :meth:`to_dict`; :class:`InvalidInputError` when a key is missing."""
        try:
            return cls(**{k: data[k] for k in ("width", "height", "fx", "fy", "cx", "cy")})
        except (KeyError, TypeError) as exc:
            raise InvalidInputError(f"camera dict needs width, height, fx, fy, cx, cy: {exc}") from exc
