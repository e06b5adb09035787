"""TS²P on flows computed elsewhere: an exact ground-truth flow, a FlowNet2 ``.flo`` file.

:func:`detect_gap_from_flows` runs the unchanged
:func:`gapflyt.perception.detect.detect_gap` pipeline with a flow "backend" that returns the given fields instead of
estimating them, so every later stage (stacking, photometric weights, Ξ,
Canny, candidates, refinement) is the one the estimated flows go through.

:func:`gapflyt.sim.oracle.ground_truth_flows` gives the renderer's exact flow
of a simulated scan; fed to TS²P it is the oracle, the upper bound any flow
estimator can reach with this pipeline.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import cv2
import numpy as np

from gapflyt.errors import InvalidInputError
from gapflyt.perception.frames import as_scan_image, match_exposure

__all__ = ["SAME_FRAME_MEAN_ABS_DIFF", "GivenFlows", "detect_gap_from_flows"]

#: A frame handed to :meth:`GivenFlows.calc` is the given one when, both
#: brought to the reference's exposure, they differ by at most this mean
#: absolute gray level (rounding of the resize and the exposure mapping).
SAME_FRAME_MEAN_ABS_DIFF = 1.0


class GivenFlows:
    """Flow backend that looks up precomputed flows by the target frame.

    :func:`gapflyt.perception.detect.detect_gap` calls ``calc(reference, frame_k)``
    for each scan frame, possibly on copies resized to the flow's size (see
    ``DetectionParams.analysis_short_side_px``). The frame is recognised by its
    pixels (after the same gray conversion and resizing), and its flow is
    returned resized to that size, displacements scaled with it.

    Parameters
    ----------
    frames : sequence of array_like, shape (H, W) or (H, W, 3)
        The scan frames, in any order.
    flows : sequence of ndarray, shape (H, W, 2)
        ``flows[k]`` is the flow from the reference to ``frames[k]``, pixels.
    name : str
        Label recorded in the detection's parameters.

    Raises
    ------
    InvalidInputError
        If the counts or sizes differ.
    """

    def __init__(self, frames: Sequence, flows: Sequence[np.ndarray], name: str = "given") -> None:
        if len(frames) != len(flows):
            raise InvalidInputError(f"{len(frames)} frames but {len(flows)} flows: give one flow per frame")
        self.name = name
        self._grays = [as_scan_image(f, f"frame {k + 1}")[0] for k, f in enumerate(frames)]
        self._flows = []
        for k, (gray, flow) in enumerate(zip(self._grays, flows)):
            flow = np.asarray(flow, np.float32)
            if flow.shape != (*gray.shape, 2):
                raise InvalidInputError(
                    f"flow {k + 1} has shape {flow.shape}, expected {(*gray.shape, 2)} for its frame"
                )
            self._flows.append(np.nan_to_num(flow))

    def __repr__(self) -> str:
        return self.name

    def calc(self, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
        h, w = gray1.shape
        candidates = [gray if gray.shape == (h, w) else cv2.resize(gray, (w, h), interpolation=cv2.INTER_LINEAR)
                      for gray in self._grays]
        match = next((k for k, c in enumerate(candidates) if np.array_equal(c, gray1)), None)
        if match is None:
            # Detection brought the frame's exposure to the reference's
            # (perception.frames.match_exposure), after resizing or before it:
            # the same frame then differs from the one given by rounding only.
            errors = [float(np.mean(cv2.absdiff(match_exposure(gray0, c)[0], gray1))) for c in candidates]
            best = int(np.argmin(errors))
            if errors[best] > SAME_FRAME_MEAN_ABS_DIFF:
                raise InvalidInputError(f"{self.name}: no flow was given for one of the frames")
            match = best
        flow = self._flows[match]
        if flow.shape[:2] == (h, w):
            return flow
        scale = np.array([w / flow.shape[1], h / flow.shape[0]], np.float32)
        return cv2.resize(flow, (w, h), interpolation=cv2.INTER_LINEAR) * scale


def detect_gap_from_flows(reference, frames: Sequence, flows: Sequence[np.ndarray], params=None, *,
                          name: str = "given", max_workers: int = 2):
    """TS²P with given flows instead of a flow backend.

    Parameters
    ----------
    reference : array_like, shape (H, W) or (H, W, 3)
    frames : sequence of array_like
        The N scan frames (used by the photometric weights and refinement).
    flows : sequence of ndarray, shape (H, W, 2)
        Flow from `reference` to each of `frames`, pixels; NaN counts as 0.
    params : DetectionParams, optional
        Refinement and tuning of :func:`gapflyt.perception.detect.detect_gap`;
        its `flow` and `fallback_flow` are replaced by the given flows.
    name : str
        Flow label stored in ``Detection.params["flow"]``.
    max_workers : int
        Threads of :func:`gapflyt.perception.detect.detect_gap`.

    Returns
    -------
    gapflyt.perception.detect.Detection

    Raises
    ------
    InvalidInputError
        If `params` is not a DetectionParams, or the flows do not match the frames.
    """
    from gapflyt.perception.detect import DetectionParams, detect_gap

    if params is None:
        params = DetectionParams()
    elif not isinstance(params, DetectionParams):
        raise InvalidInputError(f"params must be a DetectionParams, got {type(params).__name__}")
    frames = list(frames)
    # The flows given are the point of the exercise: no fallback to a backend.
    params = replace(params, flow=GivenFlows(frames, flows, name), fallback_flow=None)
    det = detect_gap(reference, frames, params, max_workers=max_workers)
    det.params["flow"] = name
    return det
