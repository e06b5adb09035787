"""Image files as a frame source: a list of files, a folder or a glob, in natural order."""

from __future__ import annotations

import glob
import re
from collections.abc import Iterator, Sequence
from pathlib import Path

from gapflyt._shared.imagefiles import read_image
from gapflyt.errors import InvalidInputError
from gapflyt.sources.frame import Frame
from gapflyt.sources.selection import FrameSelection, select

__all__ = ["IMAGE_SUFFIXES", "natural_key", "image_paths", "read_image_frames"]

#: File name endings taken as images when a folder or glob is listed (lower case).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")

_DIGITS = re.compile(r"(\d+)")
_GLOB_CHARS = re.compile(r"[*?\[]")


def natural_key(path) -> tuple:
    """Sort key that orders the numbers in a name by value: ``frame2`` < ``frame10``.

    The whole path takes part, so ``run2/0.png`` comes before ``run10/0.png``.
    """
    parts = _DIGITS.split(str(path))
    return tuple((0, int(p), p) if p.isdigit() else (1, 0, p.lower()) for p in parts if p)


def is_glob(spec: str) -> bool:
    """Whether `spec` contains glob characters (``*``, ``?``, ``[``)."""
    return bool(_GLOB_CHARS.search(str(spec)))


def image_paths(spec) -> list[Path]:
    """The image files named by `spec`, in natural order.

    Parameters
    ----------
    spec : str, Path or sequence of them
        One folder (its image files, not recursing), one glob pattern
        (``frames/*.png``), or a list of files and globs. An explicit list of
        files keeps its order; a folder or glob is sorted with :func:`natural_key`.

    Returns
    -------
    list of Path

    Raises
    ------
    InvalidInputError
        If a file does not exist, a folder holds no image, or a glob matches nothing.
    """
    specs = [spec] if isinstance(spec, (str, Path)) else list(spec)
    if not specs:
        raise InvalidInputError("no image files given")
    paths: list[Path] = []
    for item in specs:
        # An existing path is taken as it is spelled, so "cam[left]/f.png" is a file, not a pattern.
        if is_glob(str(item)) and not Path(item).exists():
            found = [Path(p) for p in glob.glob(str(item)) if Path(p).is_file()]
            if not found:
                raise InvalidInputError(f"the pattern {item} matches no file")
            paths.extend(sorted(found, key=natural_key))
        elif Path(item).is_dir():
            found = [p for p in Path(item).iterdir()
                     if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
            if not found:
                raise InvalidInputError(
                    f"the folder {item} holds no image file ({', '.join(IMAGE_SUFFIXES)})")
            paths.extend(sorted(found, key=natural_key))
        elif Path(item).is_file():
            paths.append(Path(item))
        elif Path(item).exists():
            raise InvalidInputError(f"{item} is not a regular file (a named pipe or a device?); give an image file")
        else:
            raise InvalidInputError(f"image file not found: {item}")
    return paths


def read_image_frames(paths: Sequence[Path], selection: FrameSelection) -> Iterator[Frame]:
    """Read the selected files of `paths` as frames, one at a time.

    Frames have no time (``time_s`` None). An unreadable or empty file raises
    :class:`~gapflyt.errors.InvalidInputError` naming it, when it is reached.
    """
    described = f"the {len(paths)} image files" if len(paths) != 1 else "the image file"
    candidates = ((i, None, (i, p)) for i, p in enumerate(paths))
    for index, path in select(selection, candidates, described):
        yield Frame(index=index, time_s=None, image=read_image(path), name=path.name)
