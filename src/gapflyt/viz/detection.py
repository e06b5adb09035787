"""Pictures of a detection (Ξ in colour, the opening against ground truth) and of tracking.

Colours follow the paper's figures: green G ∩ O (found), yellow G ∩ O′
(missed, false negative), red G′ ∩ O (false positive); for tracking (Fig. 11)
blue F, green B, yellow O.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from gapflyt._shared.validation import as_gray_uint8, as_mask
from gapflyt.constants import CAMERA_FRAME_RATE_HZ
from gapflyt.errors import InvalidInputError

__all__ = ["xi_to_color", "overlay_detection", "overlay_opening", "overlay_tracking", "save_png", "save_mp4"]

GREEN = np.array([40, 200, 60], np.float32)
YELLOW = np.array([250, 220, 30], np.float32)
RED = np.array([230, 40, 40], np.float32)
CYAN = np.array([0, 220, 255], np.float32)
BLUE = np.array([40, 90, 255], np.float32)
WHITE = (255, 255, 255)


def xi_to_color(xi: np.ndarray, percentile: float = 99.5, colormap: int = cv2.COLORMAP_INFERNO) -> np.ndarray:
    """Colour image of Ξ (or any non-negative map).

    Values are scaled by their `percentile`-th percentile so that a few
    extreme pixels do not wash out the picture.

    Parameters
    ----------
    xi : ndarray, shape (H, W)
        Ξ or another non-negative map; NaN counts as 0.
    percentile : float
        Percentile, in [0, 100], that maps to the top of the colour map.
    colormap : int
        An OpenCV colour map (``cv2.COLORMAP_*``).

    Returns
    -------
    rgb : ndarray of uint8, shape (H, W, 3)

    References
    ----------
    .. [1] Sanket et al., "GapFlyt", RA-L 2018, Sec. II (Ξ, the inverse stacked flow magnitude).
    """
    xi = np.nan_to_num(np.asarray(xi, np.float32))
    top = float(np.percentile(xi, percentile)) or float(xi.max()) or 1.0
    img8 = np.clip(xi / top * 255.0, 0, 255).astype(np.uint8)
    return cv2.applyColorMap(img8, colormap)[..., ::-1].copy()


def _base(image) -> np.ndarray:
    """`image` in gray as a float32 (H, W, 3) canvas, so that colours stand out."""
    gray = as_gray_uint8(image, "image")
    return np.repeat(gray[..., None], 3, axis=2).astype(np.float32)


def _tint(canvas, where, colour, alpha):
    canvas[where] = (1 - alpha) * canvas[where] + alpha * colour


def _finish(canvas: np.ndarray, contour: np.ndarray | None) -> np.ndarray:
    """The canvas as uint8 with the contour C (K, 2), when given, drawn in cyan."""
    out = np.clip(canvas, 0, 255).astype(np.uint8)
    if contour is not None and len(contour) > 1:
        cv2.polylines(out, [np.round(contour).astype(np.int32).reshape(-1, 1, 2)], True, CYAN.tolist(), 1, cv2.LINE_AA)
    return out


def overlay_detection(image, ground_truth, opening, alpha: float = 0.55, contour: np.ndarray | None = None) -> np.ndarray:
    """Detection against ground truth on a grayed `image`.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3)
    ground_truth, opening : ndarray of bool, shape (H, W)
        G and O.
    alpha : float
        Opacity of the colours.
    contour : ndarray, shape (K, 2), optional
        Detected contour C (x, y), px, drawn in cyan.

    Returns
    -------
    rgb : ndarray of uint8, shape (H, W, 3)
        Green G ∩ O, yellow G ∩ O′ (missed), red G′ ∩ O (false).

    References
    ----------
    .. [1] Sanket et al., "GapFlyt", RA-L 2018, Sec. IV-B (the colours of its detection figures; DR, AFN, AFP).
    """
    canvas = _base(image)
    g = as_mask(ground_truth, "ground truth", shape=canvas.shape[:2])
    o = as_mask(opening, "opening", shape=canvas.shape[:2])
    _tint(canvas, g & o, GREEN, alpha)
    _tint(canvas, g & ~o, YELLOW, alpha)
    _tint(canvas, ~g & o, RED, alpha)
    return _finish(canvas, contour)


def overlay_opening(image, opening, alpha: float = 0.5, contour: np.ndarray | None = None) -> np.ndarray:
    """The detected opening alone (no ground truth, e.g. real frames) in green on `image`.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3)
    opening : ndarray of bool, shape (H, W)
        O.
    alpha : float
        Opacity of the green.
    contour : ndarray, shape (K, 2), optional
        Detected contour C (x, y), px, drawn in cyan.

    Returns
    -------
    rgb : ndarray of uint8, shape (H, W, 3)
    """
    canvas = _base(image)
    o = as_mask(opening, "opening", shape=canvas.shape[:2])
    _tint(canvas, o, GREEN, alpha)
    return _finish(canvas, contour)


def overlay_tracking(image, step, true_safe_point=None, alpha: float = 0.4) -> np.ndarray:
    """One tracked frame like the paper's Fig. 11.

    Blue F, green B, yellow O (the propagated label sets), yellow dots the
    corners of F, red dots those of B, a square at the safe point x_s (blue
    when it comes from F, red from B) and a white cross at the true one.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3)
    step : gapflyt.track.TrackStep
    true_safe_point : (float, float), optional
        Ground-truth safe point (x, y), px.
    alpha : float
        Opacity of the set colours.

    Returns
    -------
    rgb : ndarray of uint8, shape (H, W, 3)

    References
    ----------
    .. [1] Sanket et al., "GapFlyt", RA-L 2018, Sec. III-A (tracking F, B and O; Fig. 11).
    """
    canvas = _base(image)
    _tint(canvas, step.opening, YELLOW, alpha)
    _tint(canvas, step.foreground, BLUE, alpha)
    _tint(canvas, step.background, GREEN, alpha)
    out = np.clip(canvas, 0, 255).astype(np.uint8)
    h, w = out.shape[:2]
    r = max(1, round(math.hypot(h, w) / 350))  # marker sizes scale with the image
    for corners, colour in ((step.corners_foreground, YELLOW), (step.corners_background, RED)):
        for x, y in np.rint(corners).astype(int):
            cv2.circle(out, (int(x), int(y)), r, colour.tolist(), -1, cv2.LINE_AA)
    if true_safe_point is not None and np.all(np.isfinite(true_safe_point)):
        tx, ty = (int(round(v)) for v in true_safe_point)
        cv2.drawMarker(out, (tx, ty), WHITE, cv2.MARKER_CROSS, 6 * r, max(1, r // 2))
    if step.safe_point_filtered is not None:
        x, y = (int(round(v)) for v in step.safe_point_filtered)
        colour = (RED if step.safe_point_source == "background" else BLUE).tolist()
        cv2.rectangle(out, (x - 3 * r, y - 3 * r), (x + 3 * r, y + 3 * r), colour, max(1, r), cv2.LINE_AA)
    return out


def save_png(path, rgb: np.ndarray) -> None:
    """Write an image as PNG, atomically, creating parent folders.

    Parameters
    ----------
    path : str or Path
    rgb : ndarray of uint8 or bool, shape (H, W, 3) or (H, W)
        RGB or gray; a bool mask is written as 255 inside, 0 outside.

    Raises
    ------
    InvalidInputError
        If OpenCV cannot encode the array.
    OSError
        If the file cannot be written.
    """
    from gapflyt._shared.outputs import write_png

    write_png(path, rgb)  # atomically: temporary file, then rename


def save_mp4(path, frames, fps: float = CAMERA_FRAME_RATE_HZ) -> None:
    """Write frames as an H.264 MP4, creating parent folders.

    Parameters
    ----------
    path : str or Path
    frames : iterable of ndarray of uint8, shape (H, W, 3)
        RGB frames of one size, H and W even (H.264 needs it).
    fps : float
        Frame rate, Hz.

    Raises
    ------
    InvalidInputError
        For no frames or an odd frame size.
    """
    import imageio.v3 as iio  # imported here: only videos need it

    frames = list(frames)
    if not frames:
        raise InvalidInputError("no frames to write")
    h, w = frames[0].shape[:2]
    if h % 2 or w % 2:
        raise InvalidInputError(f"H.264 needs an even frame size, got {h}x{w}")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, np.stack(frames), plugin="pyav", codec="libx264", fps=fps)
