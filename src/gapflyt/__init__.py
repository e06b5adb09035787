"""gapflyt: find an unknown gap with one moving camera and fly through it.

The package implements GapFlyt (Sanket et al., "GapFlyt: Active Vision Based
Minimalist Structure-less Gap Detection For Quadrotor Flight", IEEE RA-L
3(4), 2018). Each sub-package is one layer; imports run downwards only
(the import-linter contracts in ``pyproject.toml``), and the onboard layers
never import the simulator or read its ground truth.

Onboard (what runs on a vehicle), bottom to top:

``geometry``    pinhole camera and poses, derotation by the IMU attitude, morphology
``vehicle``     airframe (the Bebop 2's numbers), clearance body, state estimate, camera mount, vehicle interface
``sources``     frames from image files, videos and ROS bags, camera calibration, odometry matching
``flow``        dense optical flow backends behind one interface, ``.flo`` files, accuracy
``track``       label sets, FOE expansion fit (Algorithm 1), KLT, the gap tracker, safe point
``perception``  TS²P detection in stages (frames → flows → parallax → candidates → refine), metrics, metric gap size
``control``     controller template, PID, visual servoing
``mission``     the mission state machine over injected parts (hover → scan → detect → align → approach → traverse)
``links``       real-vehicle links: Tello (SDK 2.0) and MAVLink (PX4/ArduPilot), failsafes, network emulation

Harness (simulation, evaluation, tools), above them:

``sim``         scenes with exact ground truth, rendering, scans, rotorpy dynamics, the onboard camera, judge, harness loop
``hil``         loopback peers that play a real vehicle's side of a link
``viz``         every picture: Ξ, overlays, flow colours, flight videos and plots, report figures
``bench``       seeded benchmarks (detection, labelled datasets, tracking, flight)
``report``      the paper's experiments as one HTML/Markdown page
``cli``         the ``gapflyt`` command line tool

Shared below everything: ``_shared`` (validation, image statistics and files,
JSON, formatting), ``constants`` and ``errors``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gapflyt")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
