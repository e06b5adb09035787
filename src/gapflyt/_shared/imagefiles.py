"""Reading and writing the image files the CLI works with."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from gapflyt.errors import InvalidInputError

__all__ = ["read_image", "write_mask_png"]


def read_image(path) -> np.ndarray:
    """Read a PNG/JPEG/... file as RGB uint8 (H, W, 3) or gray uint8 (H, W).

    16-bit files are reduced to 8 bits; an alpha channel is dropped.

    Raises
    ------
    InvalidInputError
        If the file does not exist, is a folder, or cannot be decoded.
    """
    path = Path(path)
    if not path.exists():
        raise InvalidInputError(f"image file not found: {path}")
    if path.is_dir():
        raise InvalidInputError(f"expected an image file but {path} is a folder")
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise InvalidInputError(f"cannot read {path} as an image (unsupported or corrupt file)")
    if img.dtype == np.uint16:
        img = (img // 257).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise InvalidInputError(f"{path} has pixel type {img.dtype}; 8- or 16-bit images are supported")
    if img.ndim == 3:
        if img.shape[2] == 4:
            img = img[..., :3]
        img = np.ascontiguousarray(img[..., ::-1])  # OpenCV decodes BGR
    return img


def write_mask_png(path, mask: np.ndarray) -> None:
    """Write a bool mask as an 8-bit PNG: 255 inside, 0 outside."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.where(np.asarray(mask, bool), 255, 0).astype(np.uint8)):
        raise OSError(f"could not write {path}")
