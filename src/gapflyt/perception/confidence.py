"""How far to trust an opening: its calibrated confidence.

The depth contrast of an opening with its rim (how much farther it looks) is
the evidence; :func:`confidence_from_contrast` maps it to the probability
that the opening is right.
"""

from __future__ import annotations

import numpy as np

__all__ = ["confidence_from_contrast"]


def confidence_from_contrast(depth_contrast: float) -> float:
    """Probability in [0, 1] that an opening of this depth contrast is right."""
    return float(1.0 - np.exp(-max(float(depth_contrast), 0.0) / 0.3))
