"""Output files: checked before any work, written atomically.

A command checks every output path with :func:`check_output_file` or
:func:`check_output_folder` before it renders, reads or computes anything,
so a typo in ``--out-json`` costs nothing; each file is then written with
:func:`atomic_write_bytes` (a temporary file in the same folder, then one
rename), so a reader never sees a half-written file, and an interrupted
run leaves the previous file or none.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from gapflyt.errors import InvalidInputError

__all__ = ["check_output_file", "check_output_folder", "atomic_write_bytes", "encode_png", "write_png",
           "remove_stale"]


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path(".")  # pragma: no cover - "/" always exists


def _check_creatable_folder(folder: Path, what: str, shown: Path) -> None:
    """`folder` exists as a writable folder, or can be created: its nearest existing ancestor is one."""
    existing = _nearest_existing(folder)
    if not existing.is_dir():
        raise InvalidInputError(f"{what} {shown}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise InvalidInputError(f"{what} {shown}: the folder {existing} is not writable")


def check_output_file(path, what: str = "output file") -> Path:
    """Check that `path` can be written as a file, creating nothing.

    Parameters
    ----------
    path : str or Path
    what : str
        How the user named it (``"--out-json"``), for the message.

    Returns
    -------
    Path

    Raises
    ------
    InvalidInputError
        If `path` is a folder or another non-regular file (a named pipe, a
        device), exists and is read-only, or its folder cannot be created or
        written (a file stands where a folder should be, no permission).
    """
    path = Path(path)
    if path.is_dir():
        raise InvalidInputError(f"{what} {path} is a folder; give a file name")
    if path.exists() and not path.is_file():
        raise InvalidInputError(f"{what} {path} exists and is not a regular file")
    if path.is_file() and not os.access(path, os.W_OK):
        raise InvalidInputError(f"{what} {path} is not writable")
    _check_creatable_folder(path.parent, what, path)
    return path


def check_output_folder(path, what: str = "output folder") -> Path:
    """Check that `path` is a writable folder or can be created as one, creating nothing.

    Raises
    ------
    InvalidInputError
        If `path`, or a folder above it, is a file, or the nearest existing
        folder is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InvalidInputError(f"{what} {path} exists and is not a folder")
    _check_creatable_folder(path, what, path)
    return path


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and one rename.

    Parent folders are created. On any failure (or an interrupt) the
    temporary file is removed and `path` is left as it was.

    Returns
    -------
    Path
        `path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Same folder, so the rename cannot cross file systems; the process id keeps
    # parallel workers writing the same name apart.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def encode_png(image) -> bytes:
    """PNG bytes of an RGB (H, W, 3) or gray (H, W) image; a bool mask becomes 255 inside, 0 outside.

    Raises
    ------
    InvalidInputError
        If OpenCV cannot encode the array (wrong shape or type).
    """
    arr = np.asarray(image)
    if arr.dtype == bool:
        arr = arr.astype(np.uint8) * 255
    bgr = arr[..., ::-1] if arr.ndim == 3 else arr
    try:
        ok, buf = cv2.imencode(".png", np.ascontiguousarray(bgr))
    except cv2.error as exc:
        raise InvalidInputError(f"cannot encode a {arr.dtype} array of shape {arr.shape} as PNG") from exc
    if not ok:
        raise InvalidInputError(f"cannot encode a {arr.dtype} array of shape {arr.shape} as PNG")
    return buf.tobytes()


def write_png(path, image) -> Path:
    """Write an RGB or gray image (or bool mask) as a PNG file, atomically (see :func:`encode_png`)."""
    return atomic_write_bytes(path, encode_png(image))


def remove_stale(path) -> None:
    """Remove the file `path` left by an earlier run, if there is one (so it is not taken for this run's)."""
    path = Path(path)
    if path.is_file() or path.is_symlink():
        path.unlink()
