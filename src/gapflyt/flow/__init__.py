"""Dense optical flow: one function over several OpenCV backends.

Main entry points
-----------------
compute_flow(image0, image1, method="dis-balanced")
    Flow from one frame to the next, (H, W, 2) float32 pixels.
available_methods(), FLOW_METHODS, DEFAULT_FLOW_METHOD, check_flow_method(value)
    What can be passed as ``method``.
FlowBackend, register_backend(name, factory)
    Template and registry for plugging in other flow estimators.
read_flo(path), write_flo(path, flow)
    Middlebury ``.flo`` files.
endpoint_error(flow, gt_flow, valid=None), flyingchairs_epe(data_dir, methods=None)
    Accuracy against ground truth.
"""

from gapflyt.flow.accuracy import endpoint_error, flyingchairs_epe
from gapflyt.flow.backends import (
    DEFAULT_FLOW_METHOD,
    FLOW_METHODS,
    DeepFlowBackend,
    DISBackend,
    FarnebackBackend,
    FlowBackend,
    PCAFlowBackend,
    RLOFBackend,
    TVL1Backend,
    available_methods,
    check_flow_method,
    compute_flow,
    get_backend,
    register_backend,
    unregister_backend,
)
from gapflyt.flow.io import read_flo, write_flo

__all__ = [
    "compute_flow",
    "available_methods",
    "check_flow_method",
    "FLOW_METHODS",
    "DEFAULT_FLOW_METHOD",
    "FlowBackend",
    "DISBackend",
    "FarnebackBackend",
    "DeepFlowBackend",
    "RLOFBackend",
    "PCAFlowBackend",
    "TVL1Backend",
    "register_backend",
    "unregister_backend",
    "get_backend",
    "read_flo",
    "write_flo",
    "endpoint_error",
    "flyingchairs_epe",
]
