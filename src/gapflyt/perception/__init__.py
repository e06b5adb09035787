"""Gap detection by TS²P (GapFlyt Sec. II): from scan frames to the opening O and contour C.

``detect``      :func:`detect_gap`, the pipeline, and its result :class:`Detection`
``params``      :class:`DetectionParams` and the named presets
``frames``      checked scan frames at the flow's size, resizing, frame selection
``flows``       the scan's flows and their analysis-size copy
``parallax``    relative inverse depth from the stacked flows, the depth proxy and Ξ
``candidates``  candidate blobs, their checks and the opening O
``refine``      image-guided refinement of the opening's boundary
``metrics``     DR, AFN, AFP and IoU as the paper defines them
``gapsize``     the gap's metric size from the scan's odometry
``given_flow``  detection from flows computed elsewhere (e.g. FlowNet2 files)
"""

from gapflyt.perception.detect import Detection, detect_gap
from gapflyt.perception.metrics import score_detection
from gapflyt.perception.params import DETECTION_PRESETS, DetectionParams

__all__ = ["DETECTION_PRESETS", "Detection", "DetectionParams", "detect_gap", "score_detection"]
