"""The renderer's exact optical flow, standing in for a flow backend (the oracle of Table II)."""

from __future__ import annotations

import numpy as np

from gapflyt.sim.render import true_flow

__all__ = ["ground_truth_flows"]


def ground_truth_flows(scene, reference, others) -> list[np.ndarray]:
    """Exact flows from the `reference` rendered frame to each of `others`.

    Parameters
    ----------
    scene : gapflyt.sim.Scene
    reference : gapflyt.sim.RenderedFrame
    others : sequence of gapflyt.sim.RenderedFrame

    Returns
    -------
    list of ndarray of float32, shape (H, W, 2)
        NaN where a point is behind the other camera.
    """
    return [true_flow(scene, reference.camera, reference.pose, f.pose) for f in others]
