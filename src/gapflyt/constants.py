"""Physical and sensor constants shared across layers: each has its one home here.

Constants that concern one module only live in that module; the ones here are
the defaults that the simulator, the benchmarks, the onboard code and the CLI
must agree on.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. IV-A (the Bebop 2's front
   camera, whose images reach the TX2 at 30 Hz).
"""

__all__ = [
    "BACKGROUND_DEPTH_RANGE_M",
    "CAMERA_FRAME_RATE_HZ",
    "CAMERA_HFOV_DEG",
    "FOREGROUND_DEPTH_RANGE_M",
    "GRAVITY_MPS2",
    "IMAGE_HEIGHT_PX",
    "IMAGE_WIDTH_PX",
    "SCAN_STEP_M",
]

#: Standard gravity, m/s².
GRAVITY_MPS2 = 9.81

#: Default image width, pixels.
IMAGE_WIDTH_PX = 576
#: Default image height, pixels.
IMAGE_HEIGHT_PX = 384
#: Default horizontal field of view of the front camera, degrees.
CAMERA_HFOV_DEG = 70.0
#: Frame rate of the front camera's stream, Hz (Sec. IV-A).
CAMERA_FRAME_RATE_HZ = 30.0

#: Distance between consecutive stops of the active scan, metres.
SCAN_STEP_M = 0.03

#: Range of the foreground (gap) wall's distance from the camera in random scenes, metres.
FOREGROUND_DEPTH_RANGE_M = (1.5, 3.0)
#: Range of the background wall's distance from the camera in random scenes, metres.
BACKGROUND_DEPTH_RANGE_M = (4.0, 6.0)
