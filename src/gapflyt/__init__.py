"""gapflyt: find an unknown gap with one moving camera and fly through it.

The package layout follows the pipeline of GapFlyt (Sanket et al., RA-L 2018):

``flow``      dense optical flow backends behind one interface
``detect``    TS²P: temporally stacked spatial parallax → opening O, contour C
``refine``    image-guided boundary refinement of a detection
``metrics``   DR, AFN, AFP and IoU as the paper defines them
``sim``       scene renderer with exact ground truth (camera, walls, gap shapes)
``bench``     benchmarks that reproduce the paper's tables
``cli``       the ``gapflyt`` command line tool
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gapflyt")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
