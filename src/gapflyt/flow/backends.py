"""Dense optical-flow backends behind one small interface.

A backend turns two gray ``uint8`` frames into a dense flow field. Every
backend derives from :class:`FlowBackend`, the template that states the
interface (in the spirit of rotorpy's ``controller_template``)::

    class MyFlow(FlowBackend):
        name = "my-flow"

        def calc(self, gray0, gray1):
            ...                                # (H, W, 2) float32, pixels
            return flow

    register_backend("my-flow", MyFlow)
    compute_flow(frame0, frame1, method="my-flow")

The built-in backends wrap OpenCV (core and the contrib ``optflow`` module).
Which of them work depends on the OpenCV build; :func:`available_methods`
lists the ones that do.

OpenCV algorithm objects keep scratch buffers between calls and must not be
shared between threads. :func:`get_backend` therefore keeps one instance per
method *per thread* (a :class:`threading.local` cache); OpenCV releases the GIL
inside ``calc``, so threads that each use their own instance run in parallel.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from gapflyt._shared.validation import as_gray_uint8, check_same_shape
from gapflyt.errors import InvalidInputError, NoTextureError, UnknownBackendError

__all__ = [
    "compute_flow",
    "FlowBackend",
    "DISBackend",
    "FarnebackBackend",
    "DeepFlowBackend",
    "RLOFBackend",
    "PCAFlowBackend",
    "TVL1Backend",
    "FLOW_METHODS",
    "DEFAULT_FLOW_METHOD",
    "available_methods",
    "check_flow_method",
    "register_backend",
    "unregister_backend",
    "get_backend",
]


class FlowBackend:
    """Template for a dense optical-flow backend.

    Subclass it, set :attr:`name` and implement :meth:`calc`. An instance may
    keep state (OpenCV objects, a neural network) between calls; the library
    never shares one instance between threads, see :func:`get_backend`.

    Attributes
    ----------
    name : str
        Method name under which the backend is selected, e.g. ``"dis-medium"``.
    min_side_px : int
        Smallest frame side, in pixels, that the backend handles safely.
        :func:`~gapflyt.flow.compute_flow` refuses smaller frames with
        :class:`~gapflyt.errors.InvalidInputError` before calling :meth:`calc`.
    """

    name: str = "template"
    min_side_px: int = 16

    @classmethod
    def is_available(cls) -> bool:
        """Whether this backend can run in the installed OpenCV build."""
        return True

    def calc(self, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
        """Compute the dense flow from `gray0` to `gray1`.

        Parameters
        ----------
        gray0, gray1 : ndarray of uint8, shape (H, W)
            Consecutive gray frames, C-contiguous, already validated to have
            the same size.

        Returns
        -------
        flow : ndarray of float32, shape (H, W, 2)
            Displacement in pixels of each pixel of `gray0`: ``flow[..., 0]``
            is dx (to the right), ``flow[..., 1]`` is dy (downwards), so
            ``gray1[y + dy, x + dx] ~ gray0[y, x]``.
        """
        raise NotImplementedError(f"{type(self).__name__} must implement calc(gray0, gray1)")

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


def _has_cv_attr(dotted: str) -> bool:
    """Whether ``cv2.<dotted>`` exists (e.g. ``"optflow.createOptFlow_DeepFlow"``)."""
    obj: Any = cv2
    for part in dotted.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            return False
    return True


class _OpenCVDenseBackend(FlowBackend):
    """Shared plumbing for backends that wrap a ``cv2.DenseOpticalFlow`` object."""

    #: ``cv2`` attribute path the backend needs; used by :meth:`is_available`.
    requires: str = ""

    @classmethod
    def is_available(cls) -> bool:
        return _has_cv_attr(cls.requires)

    def __init__(self) -> None:
        self._algorithm = self._create()

    def _create(self):  # pragma: no cover - overridden by every subclass
        raise NotImplementedError

    def calc(self, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
        return self._algorithm.calc(gray0, gray1, None)


class DISBackend(_OpenCVDenseBackend):
    """Dense Inverse Search (Kroeger et al., ECCV 2016), ``cv2.DISOpticalFlow``.

    Parameters
    ----------
    preset : {"ultrafast", "quick", "fast", "balanced", "medium"}
        OpenCV preset: trades accuracy for speed (ultrafast stops at a
        coarser pyramid level and skips the variational refinement that
        medium runs, with roughly twice the endpoint error).
        ``"balanced"`` is gapflyt's own: OpenCV's "fast" with patches every
        3 px instead of 4 (as "medium" has), and its finest pyramid level
        chosen by image size so that it has a short side of about
        ``BALANCED_FINEST_SIDE_PX`` (a quarter of 384×576, half of 192×288):
        the same flow detail whatever the resolution. On the TS²P benchmark
        it detects nearly as well as "medium" at a fraction of its cost
        (BENCHMARKS.md has the figures). ``"quick"`` is OpenCV's "ultrafast"
        with the finest level chosen the same way: identical to it at
        384×576, but on frames reduced to 192×288 (the fast preset of
        TS²P) it keeps computing a 96 px short side instead of 48.
    """

    #: Short side, pixels, of the finest pyramid level that "balanced" computes.
    BALANCED_FINEST_SIDE_PX = 96

    requires = "DISOpticalFlow_create"
    _PRESETS = {"ultrafast": 0, "quick": 0, "fast": 1, "balanced": 1, "medium": 2}  # DISOPTICAL_FLOW_PRESET_*
    #: Presets whose finest level follows the image size (see above).
    _SIZE_ADAPTIVE = ("quick", "balanced")
    #: Settings that differ from the OpenCV preset a name starts from.
    _OVERRIDES = {"balanced": {"setPatchStride": 3}}

    def __init__(self, preset: str = "medium") -> None:
        if preset not in self._PRESETS:
            raise UnknownBackendError(
                f"unknown DIS preset {preset!r}; choose one of {sorted(self._PRESETS)}"
            )
        self.preset = preset
        self.name = f"dis-{preset}"
        super().__init__()

    def _create(self):
        dis = cv2.DISOpticalFlow_create(self._PRESETS[self.preset])
        for setter, value in self._OVERRIDES.get(self.preset, {}).items():
            getattr(dis, setter)(value)
        return dis

    def calc(self, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
        if self.preset in self._SIZE_ADAPTIVE:
            levels = int(np.floor(np.log2(max(1.0, min(gray0.shape) / self.BALANCED_FINEST_SIDE_PX))))
            self._algorithm.setFinestScale(levels)
        return super().calc(gray0, gray1)


class FarnebackBackend(_OpenCVDenseBackend):
    """Polynomial-expansion flow (Farnebäck, SCIA 2003), ``cv2.FarnebackOpticalFlow``.

    The parameters are OpenCV's tutorial values (5 levels, 15 px window,
    Gaussian window), which track larger motions than the object defaults.
    """

    name = "farneback"
    requires = "FarnebackOpticalFlow_create"

    def _create(self):
        return cv2.FarnebackOpticalFlow_create(
            numLevels=5, pyrScale=0.5, fastPyramids=False, winSize=15,
            numIters=3, polyN=5, polySigma=1.2,
            flags=cv2.OPTFLOW_FARNEBACK_GAUSSIAN,
        )


class DeepFlowBackend(_OpenCVDenseBackend):
    """DeepFlow variational refinement (Weinzaepfel et al., ICCV 2013).

    Uses ``cv2.optflow.createOptFlow_DeepFlow`` (opencv-contrib). Accurate
    but much slower than DIS (BENCHMARKS.md).
    """

    name = "deepflow"
    requires = "optflow.createOptFlow_DeepFlow"

    def _create(self):
        return cv2.optflow.createOptFlow_DeepFlow()


class TVL1Backend(_OpenCVDenseBackend):
    """Dual TV-L1 flow (Zach et al., 2007), ``cv2.optflow.DualTVL1OpticalFlow``.

    By far the slowest built-in backend (BENCHMARKS.md); meant for offline
    reference runs.
    """

    name = "tvl1"
    requires = "optflow.DualTVL1OpticalFlow_create"

    def _create(self):
        return cv2.optflow.DualTVL1OpticalFlow_create()


class RLOFBackend(FlowBackend):
    """Robust Local Optical Flow, dense variant (Senst et al., 2012/2016).

    Wraps ``cv2.optflow.calcOpticalFlowDenseRLOF``, which requires 3-channel
    8-bit frames; the gray frames are replicated to BGR.
    """

    name = "rlof"
    requires = "optflow.calcOpticalFlowDenseRLOF"
    # OpenCV 5.1's dense RLOF hangs (busy loop) on frames with a side below
    # about 40 px (or height below 32 px); 48 px leaves a margin.
    min_side_px = 48

    @classmethod
    def is_available(cls) -> bool:
        return _has_cv_attr(cls.requires)

    def calc(self, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
        bgr0 = cv2.cvtColor(gray0, cv2.COLOR_GRAY2BGR)
        bgr1 = cv2.cvtColor(gray1, cv2.COLOR_GRAY2BGR)
        return cv2.optflow.calcOpticalFlowDenseRLOF(bgr0, bgr1, None)


class PCAFlowBackend(_OpenCVDenseBackend):
    """PCA-Flow (Wulff & Black, CVPR 2015), ``cv2.optflow.createOptFlow_PCAFlow``.

    Fits a low-dimensional (18x14 DCT) basis to sparse Lucas-Kanade tracks, so
    the result is very smooth and misses small independently moving objects.

    OpenCV's implementation corrupts the heap when no sparse track survives
    (texture-less frames) and on frames less than about 56 px high. Both
    cases are refused here, with :class:`~gapflyt.errors.NoTextureError` and
    :class:`~gapflyt.errors.InvalidInputError`, instead of crashing the
    interpreter.
    """

    name = "pcaflow"
    requires = "optflow.createOptFlow_PCAFlow"
    min_side_px = 64

    # Same constants as OpenCV's OpticalFlowPCAFlow defaults (pcaflow.cpp).
    _SPARSE_RATE = 0.024
    _RETAINED_CORNERS_FRACTION = 0.2
    _OCCLUSIONS_THRESHOLD = 0.0003
    _CLAHE_CLIP_LIMIT = 14.0
    #: Fewest surviving sparse tracks accepted before calling OpenCV.
    MIN_TRACKS = 16

    #: Points tracked in the quick first pass of the texture check.
    _QUICK_CHECK_POINTS = 256

    def _create(self):
        return cv2.optflow.createOptFlow_PCAFlow()

    def _candidate_points(self, from_img: np.ndarray) -> np.ndarray:
        h, w = from_img.shape
        max_features = int(h * w * self._SPARSE_RATE)
        corners = cv2.goodFeaturesToTrack(
            from_img, int(max_features * self._RETAINED_CORNERS_FRACTION), 0.005, 3
        )
        points = [] if corners is None else [tuple(p) for p in corners.reshape(-1, 2)]
        if max_features > len(points):
            step = max(1, int(np.sqrt(h * w / (max_features - len(points)))))
            points += [(x, y) for x in range(step // 2, w, step) for y in range(step // 2, h, step)]
        return np.asarray(points, np.float32).reshape(-1, 1, 2)

    def _count_round_trips(self, from_img, to_img, pts0: np.ndarray) -> int:
        if len(pts0) == 0:
            return 0
        pts1, status, _ = cv2.calcOpticalFlowPyrLK(from_img, to_img, pts0, None)
        keep = status.ravel().astype(bool)
        if not keep.any():
            return 0
        pts0, pts1 = pts0[keep], pts1[keep]
        back, status_back, _ = cv2.calcOpticalFlowPyrLK(to_img, from_img, pts1, None)
        round_trip_sq = ((pts0 - back) ** 2).sum(axis=-1).ravel()
        h, w = from_img.shape
        threshold = self._OCCLUSIONS_THRESHOLD * np.sqrt(h * w)
        return int(np.count_nonzero(status_back.ravel().astype(bool) & (round_trip_sq <= threshold)))

    def _enough_tracks(self, gray0: np.ndarray, gray1: np.ndarray) -> tuple[bool, int]:
        # Replays the track selection of OpenCV's pcaflow.cpp (CLAHE, corners
        # plus a grid, forward-backward LK check) to predict whether OpenCV
        # would be left with no tracks, the case that crashes it. LK tracks
        # points independently, so survivors of a subsample are survivors of
        # the full set: a small subsample usually settles it at a fraction
        # of the cost of the full replay.
        clahe = cv2.createCLAHE(clipLimit=self._CLAHE_CLIP_LIMIT)
        from_img, to_img = clahe.apply(gray0), clahe.apply(gray1)
        candidates = self._candidate_points(from_img)
        stride = max(1, len(candidates) // self._QUICK_CHECK_POINTS)
        if stride > 1:
            quick = self._count_round_trips(from_img, to_img, np.ascontiguousarray(candidates[::stride]))
            if quick >= self.MIN_TRACKS:
                return True, quick
        tracks = self._count_round_trips(from_img, to_img, candidates)
        return tracks >= self.MIN_TRACKS, tracks

    def calc(self, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
        enough, tracks = self._enough_tracks(gray0, gray1)
        if not enough:
            raise NoTextureError(
                f"pcaflow found only {tracks} trackable points (needs {self.MIN_TRACKS}); "
                "the frames have too little texture for PCA-Flow"
            )
        return super().calc(gray0, gray1)


# name -> (factory, backend class whose is_available() decides availability).
_BUILTIN_FACTORIES: dict[str, tuple[Callable[[], Any], type[FlowBackend]]] = {
    "dis-ultrafast": (lambda: DISBackend("ultrafast"), DISBackend),
    "dis-quick": (lambda: DISBackend("quick"), DISBackend),
    "dis-fast": (lambda: DISBackend("fast"), DISBackend),
    "dis-balanced": (lambda: DISBackend("balanced"), DISBackend),
    "dis-medium": (lambda: DISBackend("medium"), DISBackend),
    "farneback": (FarnebackBackend, FarnebackBackend),
    "deepflow": (DeepFlowBackend, DeepFlowBackend),
    "rlof": (RLOFBackend, RLOFBackend),
    "pcaflow": (PCAFlowBackend, PCAFlowBackend),
    "tvl1": (TVL1Backend, TVL1Backend),
}

#: Names of all built-in methods, whether or not this OpenCV build has them.
FLOW_METHODS: tuple[str, ...] = tuple(_BUILTIN_FACTORIES)

#: Method used when none is given: the best detection within TS²P's time
#: budget (BENCHMARKS.md).
DEFAULT_FLOW_METHOD = "dis-balanced"

# User backends added with register_backend; guarded by a lock because
# registration may race with lookups from worker threads.
_registered: dict[str, Callable[[], Any]] = {}
_registry_lock = threading.Lock()

# Per-thread cache: name -> (factory, instance). The factory is stored so that
# re-registering a name invalidates instances created from the old factory.
_thread_cache = threading.local()


def available_methods() -> list[str]:
    """Names of the flow methods that work in this installation.

    Returns
    -------
    names : list of str
        Built-in methods whose OpenCV functions exist in the installed build,
        in the order of :data:`FLOW_METHODS`, followed by the names added with
        :func:`register_backend` in registration order.
    """
    names = [name for name, (_, cls) in _BUILTIN_FACTORIES.items() if cls.is_available()]
    with _registry_lock:
        names += [name for name in _registered if name not in names]
    return names


def register_backend(name: str, factory: Callable[[], Any], *, replace: bool = False) -> None:
    """Make a user flow backend selectable by name.

    Parameters
    ----------
    name : str
        Method name to register, e.g. ``"flownet2"``.
    factory : callable
        Called without arguments, once per thread, to create the backend: a
        :class:`FlowBackend` subclass itself or any function returning an
        object with a ``calc(gray0, gray1) -> flow`` method.
    replace : bool
        Allow replacing an existing registration or a built-in method of the
        same name. Without it, reusing a name raises.

    Raises
    ------
    InvalidInputError
        If `name` is not a non-empty string, `factory` is not callable, or the
        name is taken and `replace` is false.
    """
    if not isinstance(name, str) or not name.strip():
        raise InvalidInputError(f"backend name must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise InvalidInputError(
            f"factory for backend {name!r} must be callable (a FlowBackend subclass or a "
            f"function returning one), got {type(factory).__name__}"
        )
    with _registry_lock:
        if not replace and (name in _registered or name in _BUILTIN_FACTORIES):
            raise InvalidInputError(
                f"flow backend {name!r} already exists; pass replace=True to override it"
            )
        _registered[name] = factory


def unregister_backend(name: str) -> None:
    """Remove a backend added with :func:`register_backend`.

    Raises
    ------
    UnknownBackendError
        If `name` was not registered (built-in methods cannot be removed).
    """
    with _registry_lock:
        if name not in _registered:
            raise UnknownBackendError(f"no user-registered flow backend named {name!r}")
        del _registered[name]


def _unknown_method_message(method: str) -> str:
    return (
        f"unknown flow method {method!r}; valid methods are: "
        + ", ".join(available_methods())
    )


def _factory_for(method: str) -> Callable[[], Any]:
    with _registry_lock:
        user_factory = _registered.get(method)
    if user_factory is not None:
        return user_factory
    if method in _BUILTIN_FACTORIES:
        factory, cls = _BUILTIN_FACTORIES[method]
        if not cls.is_available():
            needs = getattr(cls, "requires", "?")
            raise UnknownBackendError(
                f"flow method {method!r} is unavailable in this OpenCV build "
                f"(cv2 {cv2.__version__} lacks cv2.{needs}; it comes with "
                "opencv-contrib-python). Available methods: " + ", ".join(available_methods())
            )
        return factory
    raise UnknownBackendError(_unknown_method_message(method))


def get_backend(method: str = DEFAULT_FLOW_METHOD):
    """Return this thread's instance of the backend called `method`.

    The instance is created on first use in each thread and reused after
    that, so OpenCV objects are never shared between threads.

    Parameters
    ----------
    method : str
        One of :func:`available_methods`.

    Returns
    -------
    backend : FlowBackend or object with ``calc(gray0, gray1)``

    Raises
    ------
    UnknownBackendError
        If `method` is not a known name, or names a built-in method that the
        installed OpenCV lacks. The message lists the valid names.
    """
    if not isinstance(method, str):
        raise UnknownBackendError(
            f"flow method must be a name or an object with a calc(gray0, gray1) method, "
            f"got {type(method).__name__}; valid methods are: " + ", ".join(available_methods())
        )
    factory = _factory_for(method)
    cache = getattr(_thread_cache, "backends", None)
    if cache is None:
        cache = _thread_cache.backends = {}
    cached = cache.get(method)
    if cached is not None and cached[0] is factory:
        return cached[1]
    backend = factory()
    if not callable(getattr(backend, "calc", None)):
        raise InvalidInputError(
            f"factory of flow backend {method!r} returned {type(backend).__name__}, "
            "which has no calc(gray0, gray1) method"
        )
    cache[method] = (factory, backend)
    return backend


def check_flow_method(value, name: str = "flow", *, allow_object: bool = True):
    """Return `value` when it selects a flow backend.

    Parameters
    ----------
    value : str or object
        A name of :func:`available_methods` (built-in or registered), or, with
        `allow_object`, an object with a ``calc(gray0, gray1)`` method.
    name : str
        Name of the field, used in error messages.
    allow_object : bool
        Accept backend objects besides names.

    Raises
    ------
    UnknownBackendError
        For an unknown name or a built-in this OpenCV build lacks (the message
        lists the valid names), or a value that is neither a name nor, when
        allowed, a backend object.
    """
    if allow_object and not isinstance(value, str) and callable(getattr(value, "calc", None)):
        return value
    if not isinstance(value, str):
        accepted = "a flow method name" + (" or an object with a calc(gray0, gray1) method" if allow_object else "")
        raise UnknownBackendError(
            f"{name} must be {accepted}, got {type(value).__name__}; valid methods are: "
            + ", ".join(available_methods())
        )
    try:
        _factory_for(value)
    except UnknownBackendError as exc:
        raise UnknownBackendError(f"{name}: {exc}") from None
    return value


def _backend_label(backend) -> str:
    return str(getattr(backend, "name", type(backend).__name__))


def _resolve_backend(method):
    """The backend `method` names (this thread's instance) or `method` itself when it has ``calc``."""
    if not isinstance(method, str) and callable(getattr(method, "calc", None)):
        return method
    return get_backend(method)  # raises UnknownBackendError listing valid names


def _check_frame_size(backend, shape: tuple[int, int]) -> None:
    """Refuse frames smaller than the backend's ``min_side_px``."""
    h, w = shape
    min_side = int(getattr(backend, "min_side_px", 0))
    if min(h, w) < min_side:
        raise InvalidInputError(
            f"frames are {h}x{w} pixels but flow method {_backend_label(backend)!r} needs at least "
            f"{min_side} px per side"
        )


def _run_backend(backend, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
    """``backend.calc`` on the two frames, its OpenCV errors as :class:`InvalidInputError`."""
    try:
        if isinstance(backend, cv2.DenseOpticalFlow):
            return backend.calc(gray0, gray1, None)
        return backend.calc(gray0, gray1)
    except cv2.error as exc:
        # Keep the assertion text, not the C++ source location lines around it.
        detail = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        h, w = gray0.shape
        raise InvalidInputError(
            f"flow method {_backend_label(backend)!r} failed on {h}x{w} frames: {detail}"
        ) from exc


def _finite_flow(flow, shape: tuple[int, int], label: str) -> np.ndarray:
    """`flow` as float32 (H, W, 2) with non-finite values set to 0; a wrong shape raises."""
    flow = np.asarray(flow)
    h, w = shape
    if flow.shape != (h, w, 2):
        raise InvalidInputError(
            f"flow method {label!r} returned an array of shape {flow.shape}, "
            f"expected {(h, w, 2)} for {h}x{w} frames"
        )
    flow = flow.astype(np.float32, copy=False)
    finite = np.isfinite(flow)
    if not finite.all():
        flow = np.where(finite, flow, np.float32(0.0))
    return flow


def compute_flow(image0, image1, method=DEFAULT_FLOW_METHOD) -> np.ndarray:
    """Dense optical flow from `image0` to `image1`.

    Parameters
    ----------
    image0, image1 : array_like, shape (H, W) or (H, W, 3)
        Consecutive frames of the same size: gray or RGB, ``uint8`` or
        floating point in [0, 1] (see
        :func:`gapflyt._shared.validation.as_gray_uint8`). Colour frames are
        converted to gray (BT.601 luma).
    method : str or object, optional
        Name of a method from :func:`available_methods` (default
        :data:`DEFAULT_FLOW_METHOD`, ``"dis-balanced"``), or a backend object
        with a ``calc(gray0, gray1) -> flow`` method such as a
        :class:`FlowBackend` instance or an OpenCV ``cv2.DenseOpticalFlow``.
        An object passed in is used as is: sharing it between threads is the
        caller's responsibility.

    Returns
    -------
    flow : ndarray of float32, shape (H, W, 2)
        Displacement in pixels: ``flow[..., 0]`` is dx (right), ``flow[..., 1]``
        is dy (down). Always finite; non-finite backend output is set to 0.

    Raises
    ------
    InvalidInputError
        If a frame is not a valid image (empty, wrong ndim or channels, NaN,
        out of range), the sizes differ, a frame is smaller than the method
        supports, or the backend fails or returns a field of the wrong shape.
    UnknownBackendError
        If `method` is an unknown name or a method this OpenCV build lacks.
    NoTextureError
        If the method finds nothing to track (only PCA-Flow checks this).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> frame0 = rng.integers(0, 256, (64, 64), dtype=np.uint8)
    >>> compute_flow(frame0, frame0).shape
    (64, 64, 2)
    """
    gray0 = as_gray_uint8(image0, "image0")
    gray1 = as_gray_uint8(image1, "image1")
    check_same_shape([gray0, gray1], ["image0", "image1"])
    backend = _resolve_backend(method)
    _check_frame_size(backend, gray0.shape)
    return _finite_flow(_run_backend(backend, gray0, gray1), gray0.shape, _backend_label(backend))
