"""Gap detection by TS²P (GapFlyt Sec. III-A): from scan frames to the opening O and contour C.

``detect``      :func:`detect_gap`, the pipeline and its parameters
``parallax``    relative inverse depth from the stacked flows
``refine``      image-guided refinement of the opening's boundary
``metrics``     DR, AFN, AFP and IoU as the paper defines them
``gapsize``     the gap's metric size from the scan's odometry
``given_flow``  detection from flows computed elsewhere (e.g. FlowNet2 files)
"""

from gapflyt.perception.detect import Detection, DetectionParams, detect_gap
from gapflyt.perception.metrics import score_detection

__all__ = ["Detection", "DetectionParams", "detect_gap", "score_detection"]
