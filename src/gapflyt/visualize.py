"""Pictures of a detection: Ξ in colour and the opening against ground truth.

Colours follow the paper's figures: green G ∩ O (found), yellow G ∩ O′
(missed, false negative), red G′ ∩ O (false positive).
"""

from __future__ import annotations

import cv2
import numpy as np

from ._validation import as_gray_uint8, as_mask

__all__ = ["xi_to_color", "overlay_detection", "overlay_opening", "save_png"]

GREEN = np.array([40, 200, 60], np.float32)
YELLOW = np.array([250, 220, 30], np.float32)
RED = np.array([230, 40, 40], np.float32)
CYAN = np.array([0, 220, 255], np.float32)


def xi_to_color(xi: np.ndarray, percentile: float = 99.5, colormap: int = cv2.COLORMAP_INFERNO) -> np.ndarray:
    """Colour image of Ξ (or any non-negative map), RGB uint8 (H, W, 3).

    Values are scaled by their `percentile`-th percentile so that a few
    extreme pixels do not wash out the picture.
    """
    xi = np.nan_to_num(np.asarray(xi, np.float32))
    top = float(np.percentile(xi, percentile)) or float(xi.max()) or 1.0
    img8 = np.clip(xi / top * 255.0, 0, 255).astype(np.uint8)
    return cv2.applyColorMap(img8, colormap)[..., ::-1].copy()


def _base(image) -> np.ndarray:
    gray = as_gray_uint8(image, "image")
    return np.repeat(gray[..., None], 3, axis=2).astype(np.float32)


def _tint(canvas, where, colour, alpha):
    canvas[where] = (1 - alpha) * canvas[where] + alpha * colour


def overlay_detection(image, ground_truth, opening, alpha: float = 0.55, contour: np.ndarray | None = None) -> np.ndarray:
    """Detection against ground truth on a grayed `image`, RGB uint8 (H, W, 3).

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3)
    ground_truth, opening : ndarray of bool, shape (H, W)
        G and O.
    alpha : float
        Opacity of the colours.
    contour : ndarray, shape (K, 2), optional
        Detected contour C, drawn in cyan.
    """
    canvas = _base(image)
    g = as_mask(ground_truth, "ground truth", shape=canvas.shape[:2])
    o = as_mask(opening, "opening", shape=canvas.shape[:2])
    _tint(canvas, g & o, GREEN, alpha)
    _tint(canvas, g & ~o, YELLOW, alpha)
    _tint(canvas, ~g & o, RED, alpha)
    out = np.clip(canvas, 0, 255).astype(np.uint8)
    if contour is not None and len(contour) > 1:
        cv2.polylines(out, [np.round(contour).astype(np.int32).reshape(-1, 1, 2)], True, CYAN.tolist(), 1, cv2.LINE_AA)
    return out


def overlay_opening(image, opening, alpha: float = 0.5, contour: np.ndarray | None = None) -> np.ndarray:
    """The detected opening alone (no ground truth) on `image`, RGB uint8 (H, W, 3)."""
    canvas = _base(image)
    o = as_mask(opening, "opening", shape=canvas.shape[:2])
    _tint(canvas, o, GREEN, alpha)
    out = np.clip(canvas, 0, 255).astype(np.uint8)
    if contour is not None and len(contour) > 1:
        cv2.polylines(out, [np.round(contour).astype(np.int32).reshape(-1, 1, 2)], True, CYAN.tolist(), 1, cv2.LINE_AA)
    return out


def save_png(path, rgb: np.ndarray) -> None:
    """Write an RGB (or gray) uint8 image as PNG, creating parent folders."""
    from pathlib import Path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arr = np.asarray(rgb)
    if arr.dtype == bool:
        arr = arr.astype(np.uint8) * 255
    bgr = arr[..., ::-1] if arr.ndim == 3 else arr
    if not cv2.imwrite(str(path), np.ascontiguousarray(bgr)):
        raise OSError(f"could not write {path}")
