"""Reading and writing the image files the CLI works with."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from gapflyt._shared.limits import check_image_size
from gapflyt._shared.outputs import write_png
from gapflyt.errors import InvalidInputError

__all__ = ["read_image", "write_mask_png"]


def read_image(path) -> np.ndarray:
    """Read a PNG/JPEG/... file as RGB uint8 (H, W, 3) or gray uint8 (H, W).

    16-bit files are reduced to 8 bits; an alpha channel is dropped.

    Raises
    ------
    InvalidInputError
        If the file does not exist, is a folder or another non-regular file (a
        named pipe would block the read forever), its header announces a size
        that :func:`gapflyt._shared.limits.check_image_size` refuses (checked
        before decoding), or it cannot be decoded.
    """
    path = Path(path)
    if not path.exists():
        raise InvalidInputError(f"image file not found: {path}")
    if path.is_dir():
        raise InvalidInputError(f"expected an image file but {path} is a folder")
    if not path.is_file():
        raise InvalidInputError(f"{path} is not a regular file (a named pipe or a device?); give an image file")
    _check_header_size(path)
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


def _check_header_size(path: Path) -> None:
    """Refuse an oversized image from its header alone, before decoding allocates it."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            width, height = img.size
    except Image.DecompressionBombError as exc:
        raise InvalidInputError(f"{path} is too large to read: {exc}") from exc
    except (UnidentifiedImageError, OSError, ValueError):
        return  # not a format Pillow reads, or corrupt: OpenCV decides below
    check_image_size(width, height, str(path))


def write_mask_png(path, mask: np.ndarray) -> None:
    """Write a bool mask as an 8-bit PNG, atomically: 255 inside, 0 outside."""
    write_png(path, np.asarray(mask, bool))
