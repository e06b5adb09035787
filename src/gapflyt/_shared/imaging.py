"""Small array helpers shared by the image-processing stages."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

#: Statistics over whole images are taken on every n-th pixel in each direction:
#: at 384×576 that is still ~55 000 samples, a quarter of all pixels.
STATS_STRIDE = 2


@lru_cache(maxsize=8)
def pixel_grid(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Read-only float32 (H, W) arrays of pixel x and y coordinates (cached per size)."""
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    xs.flags.writeable = False
    ys.flags.writeable = False
    return xs, ys
