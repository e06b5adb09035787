"""Detection benchmark: the paper's Table II on seeded random scenes.

Each trial renders a random scene (gap shape, textures, Z_F in 1.5–3 m, Z_B in
4–6 m), flies the paper's diagonal scan in front of it, runs TS²P on the N+1
frames and scores the opening against the exact ground truth G of the
reference frame with the paper's DR, AFN and AFP.

The flow name :data:`ORACLE_FLOW` runs the same pipeline on the renderer's
exact flow (:func:`gapflyt.sim.oracle.ground_truth_flows`): the upper bound
of TS²P with a perfect flow estimator.
"""

from __future__ import annotations

import functools
import time
from dataclasses import asdict, dataclass, field, replace

import cv2
import numpy as np

from gapflyt._shared.limits import MAX_SCAN_FRAMES, check_count, check_image_size
from gapflyt._shared.validation import check_bool, check_instance
from gapflyt.bench.executor import TrialsInterrupted, run_trials, seed_list
from gapflyt.bench.record import machine_record
from gapflyt.constants import (
    BACKGROUND_DEPTH_RANGE_M,
    CAMERA_HFOV_DEG,
    FOREGROUND_DEPTH_RANGE_M,
    IMAGE_HEIGHT_PX,
    IMAGE_WIDTH_PX,
    SCAN_STEP_M,
)
from gapflyt.errors import InvalidInputError
from gapflyt.perception.detect import DetectionParams, detect_gap
from gapflyt.perception.metrics import TrialScore, aggregate, score_detection

#: Flow name of the ground-truth ("oracle") flow in :class:`DetectionBenchConfig`.
ORACLE_FLOW = "oracle"

__all__ = ["ORACLE_FLOW", "DetectionBenchConfig", "render_trial_scan", "flow_for_trial", "trial_detection_params",
           "detection_trial", "run_detection_benchmark", "summarize_detection_trials"]


@dataclass(frozen=True)
class DetectionBenchConfig:
    """Everything a detection trial depends on besides its seed.

    Attributes
    ----------
    detection : DetectionParams
        Flow backends, refinement and tuning of TS²P.
    oracle_flow : bool
        Run TS²P on the renderer's exact flow instead of ``detection.flow``,
        with no fallback (the oracle is the upper bound).
    image_height, image_width : int
        Rendered frame size, pixels (the scene is rendered at this size).
    n_frames : int
        N, scan frames besides the reference.
    step_m : float
        Distance between consecutive scan poses, metres (diagonal in X–Z).
    hfov_deg : float
        Horizontal field of view of the camera, degrees.
    noise_sigma : float
        Standard deviation of the additive sensor noise, gray levels (0-255).
    z_foreground_range_m, z_background_range_m : tuple of float
        Ranges the foreground and background distances are drawn from.
    textures : (str, str) or None
        Foreground and background texture names; None draws two at random.
    relief_amplitude_m, relief_wavelength_m : float
        Depth relief of the foreground wall (:class:`gapflyt.sim.Relief`,
        seeded by the trial); amplitude 0 is a flat wall.
    """

    detection: DetectionParams = field(default_factory=DetectionParams)
    oracle_flow: bool = False
    image_height: int = IMAGE_HEIGHT_PX
    image_width: int = IMAGE_WIDTH_PX
    n_frames: int = 4
    step_m: float = SCAN_STEP_M
    hfov_deg: float = CAMERA_HFOV_DEG
    noise_sigma: float = 2.0
    z_foreground_range_m: tuple[float, float] = FOREGROUND_DEPTH_RANGE_M
    z_background_range_m: tuple[float, float] = BACKGROUND_DEPTH_RANGE_M
    textures: tuple[str, str] | None = None
    relief_amplitude_m: float = 0.0
    relief_wavelength_m: float = 0.3

    def __post_init__(self):
        # The sizes are checked here, before a trial renders anything (limits: gapflyt._shared.limits).
        check_instance(self.detection, "detection", DetectionParams)
        check_bool(self.oracle_flow, "oracle_flow")
        check_image_size(self.image_width, self.image_height, "image_width × image_height")
        check_count(self.n_frames, "n_frames", 1, MAX_SCAN_FRAMES)

    @property
    def flow(self) -> str:
        """Name of the flow of the first attempt: :data:`ORACLE_FLOW` or ``detection.flow``."""
        return ORACLE_FLOW if self.oracle_flow else self.detection.flow

    @property
    def refine(self) -> bool | str:
        """``detection.refine``."""
        return self.detection.refine

    @property
    def effective_fallback_flow(self) -> str | None:
        """The fallback actually used: none behind the oracle (it is the upper bound)."""
        return None if self.oracle_flow else self.detection.fallback_flow

    def with_method(self, flow: str, refine: bool | str) -> DetectionBenchConfig:
        """This configuration with the flow `flow` (or :data:`ORACLE_FLOW`) and refinement `refine`."""
        if flow == ORACLE_FLOW:
            return replace(self, oracle_flow=True, detection=replace(self.detection, refine=refine))
        return replace(self, oracle_flow=False, detection=replace(self.detection, flow=flow, refine=refine))

    def describe(self) -> dict:
        return asdict(self)


def render_trial_scan(seed: int, config: DetectionBenchConfig):
    """Scene, camera and rendered scan frames of one trial.

    Returns
    -------
    scene : gapflyt.sim.Scene
    frames : list of gapflyt.sim.RenderedFrame
        N + 1 frames; the reference is ``frames[reference_index(N)]``.
    ref_index : int
    """
    from gapflyt import sim

    # Scenes are drawn for the full-size camera so that a trial's scene is the
    # same at every image size; only the rendering resolution changes.
    poses = sim.scan_poses(sim.Pose.looking_forward(), n_frames=config.n_frames, step_m=config.step_m)
    scene = sim.random_scene(
        seed,
        z_foreground_range_m=config.z_foreground_range_m,
        z_background_range_m=config.z_background_range_m,
        camera=sim.scan_camera(hfov_deg=config.hfov_deg),
        poses=poses,
        **({"textures": config.textures} if config.textures else {}),
    )
    if config.textures and scene.foreground.texture.name != sim.load_texture(config.textures[0]).name:
        # random_scene draws which of the two names goes in front.
        scene.foreground.texture, scene.background.texture = scene.background.texture, scene.foreground.texture
    relief = None
    if config.relief_amplitude_m > 0:
        relief = sim.Relief(config.relief_amplitude_m, config.relief_wavelength_m, seed=seed)
    frames, ref_index = sim.simulate_scan(
        scene, n_frames=config.n_frames, step_m=config.step_m, width=config.image_width,
        height=config.image_height, hfov_deg=config.hfov_deg, noise_sigma=config.noise_sigma, seed=seed, relief=relief,
    )
    return scene, frames, ref_index


def flow_for_trial(scene, frames, ref_index: int, config: DetectionBenchConfig):
    """The flow backend of a trial's scan.

    The configured backend name, or with `config.oracle_flow` a backend that
    returns the exact flows of the scan.
    """
    if not config.oracle_flow:
        return config.detection.flow
    from gapflyt.perception.given_flow import GivenFlows
    from gapflyt.sim.oracle import ground_truth_flows

    others = [f for i, f in enumerate(frames) if i != ref_index]
    return GivenFlows([f.image for f in others], ground_truth_flows(scene, frames[ref_index], others), name=ORACLE_FLOW)


def trial_detection_params(scene, frames, ref_index: int, config: DetectionBenchConfig) -> DetectionParams:
    """The :class:`DetectionParams` that TS²P runs with on a trial's scan.

    ``config.detection``, or with `config.oracle_flow` the same parameters on
    the exact flow of the scan and without fallback.
    """
    if not config.oracle_flow:
        return config.detection
    flow = flow_for_trial(scene, frames, ref_index, config)
    return replace(config.detection, flow=flow, fallback_flow=None)


def detection_trial(seed: int, config: DetectionBenchConfig) -> dict:
    """Run one seeded trial; JSON-ready dict with the scores and timings."""
    scene, frames, ref_index = render_trial_scan(seed, config)
    reference = frames[ref_index]
    others = [f.image for i, f in enumerate(frames) if i != ref_index]
    params = trial_detection_params(scene, frames, ref_index, config)
    t0 = time.perf_counter()
    try:
        det = detect_gap(reference.image, others, params)
    except InvalidInputError as exc:
        # The scene is valid by construction, so a refusal here is the
        # method's failure (e.g. a flow that sees no motion): a missed trial.
        ms = (time.perf_counter() - t0) * 1e3
        return {
            "seed": seed, "shape": scene.shape, "found": False, "reason": f"refused: {exc}",
            "coverage": 0.0, "false_negative": 1.0, "false_positive": 0.0, "iou": 0.0,
            "ms": ms, "timings_ms": {"total": ms},
        }
    score = score_detection(reference.gap_mask, det.opening)
    return {
        "seed": seed,
        "shape": scene.shape,
        "found": det.found,
        "reason": det.reason,
        "coverage": score.coverage,
        "false_negative": score.false_negative,
        "false_positive": score.false_positive,
        "iou": score.iou,
        "ms": det.timings_ms["total"],
        # With the stage timings, so that comparisons of results leave it out like every timing.
        "timings_ms": {**det.timings_ms, **_interleaved_reference(seed, frames, ref_index)},
    }


def method_label(flow: str, refine: bool | str, fallback_flow: str | None = None) -> str:
    """Row label like ``TS2P (dis-balanced→dis-medium + auto)``."""
    from gapflyt.perception.refine import DEFAULT_REFINE_METHOD

    ref = refine if isinstance(refine, str) else (DEFAULT_REFINE_METHOD if refine else "")
    fallback = f"→{fallback_flow}" if fallback_flow and fallback_flow != flow else ""
    return f"TS2P ({flow}{fallback}{' + ' + ref if ref else ''})"


def run_detection_benchmark(
    trials: int = 150,
    first_seed: int = 0,
    config: DetectionBenchConfig | None = None,
    workers: int = 1,
    on_result=None,
    executor: str | None = None,
    done: dict | None = None,
) -> dict:
    """Run the benchmark; returns the JSON object the CLI prints and writes.

    `done` holds trials by seed that ran before (``--resume``, see
    :func:`gapflyt.bench.resume.load_resume`); they are not run again.

    `executor` is that of :func:`.executor.run_trials` (default: local processes).

    Keys: ``method``, ``trials``, ``seeds``, ``median_ms``, ``dr``, ``afn``,
    ``afp`` (fractions), plus ``mean_iou``, ``config``, ``machine`` and the
    per-trial records under ``per_trial`` (see :func:`summarize_detection_trials`).

    Raises
    ------
    InvalidInputError
        For a `config` that is not a :class:`DetectionBenchConfig`, bad
        `trials`, `first_seed` or `workers`, before any trial runs.
    TrialsInterrupted
        On Ctrl-C, with ``partial`` set to the summary of the trials done.
    """
    config = check_instance(DetectionBenchConfig() if config is None else config, "config", DetectionBenchConfig)
    seeds = seed_list(first_seed, trials)
    reference_ms = reference_flow_ms(config)
    try:
        results = run_trials(functools.partial(detection_trial, config=config), seeds, workers=workers,
                             on_result=on_result, executor=executor, done=done)
    except TrialsInterrupted as exc:
        exc.partial = summarize_detection_trials(exc.results, seeds, config, workers, reference_ms)
        raise
    return summarize_detection_trials(results, seeds, config, workers, reference_ms)


#: The run-time reference of ``bench detect``: this many single-thread
#: OpenCV DIS-medium flows on the benchmark's frames, measured in the same run.
REFERENCE_FLOWS = 4


#: Every this many seeds a trial also times the reference on its own frames,
#: inside the worker, right after its detection: the ratio then compares times
#: taken under the same load (a pool of busy workers on a shared machine), which
#: a reference timed alone before the trials is not.
REFERENCE_EVERY = 5


def _interleaved_reference(seed: int, frames, ref_index: int) -> dict:
    """``{"reference": ms}`` for the seeds that time the reference (:data:`REFERENCE_EVERY`), else ``{}``."""
    if seed % REFERENCE_EVERY:
        return {}
    return {"reference": reference_flow_ms_on(frames, ref_index, repeats=1)}


def reference_flow_ms(config: DetectionBenchConfig, repeats: int = 3) -> float:
    """Median wall time (ms) of :data:`REFERENCE_FLOWS` single-thread DIS-medium flows on trial 0's frames.

    Detection times are reported as a ratio to it, which holds across machines.
    """
    _, frames, ref = render_trial_scan(0, config)
    return reference_flow_ms_on(frames, ref, repeats)


def reference_flow_ms_on(frames, ref: int, repeats: int = 3) -> float:
    """Median wall time (ms) of :data:`REFERENCE_FLOWS` single-thread DIS-medium flows, reference to the others.

    Parameters
    ----------
    frames : list of gapflyt.sim.RenderedFrame
        A trial's scan; ``frames[ref]`` is the reference.
    ref : int
    repeats : int
        Timed repetitions of the four flows; the median is returned.
    """
    gray = [cv2.cvtColor(f.image, cv2.COLOR_RGB2GRAY) if f.image.ndim == 3 else f.image for f in frames]
    others = [g for i, g in enumerate(gray) if i != ref] or gray[:1]
    pairs = [(gray[ref], others[k % len(others)]) for k in range(REFERENCE_FLOWS)]
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for a, b in pairs:
                dis.calc(a, b, None)
            times.append((time.perf_counter() - t0) * 1e3)
    finally:
        cv2.setNumThreads(threads)
    return float(np.median(times))


def _timing_summary(results: list[dict], alone_ms: float | None) -> dict:
    """Median detection time and its ratio to the reference timed in the workers (and to the one timed alone).

    ``reference_ms`` is the median of the references the trials timed
    (:data:`REFERENCE_EVERY`); when no trial timed one (a short run), the
    reference timed alone before the trials stands in.
    """
    median = float(np.median([r["ms"] for r in results])) if results else None
    in_workers = [r["timings_ms"]["reference"] for r in results if "reference" in r.get("timings_ms", {})]
    reference = float(np.median(in_workers)) if in_workers else alone_ms
    return {
        "median_ms": median,
        "reference_ms": reference,
        "reference": f"{REFERENCE_FLOWS} single-thread OpenCV DIS-medium flows on the benchmark's frames, timed "
                     + (f"inside the workers on {len(in_workers)} trials (every {REFERENCE_EVERY}th seed)"
                        if in_workers else "alone before the trials"),
        "reference_timings": len(in_workers),
        "ratio_to_reference": median / reference if median is not None and reference else None,
        "reference_alone_ms": alone_ms,
        "ratio_to_reference_alone": median / alone_ms if median is not None and alone_ms else None,
    }


def summarize_detection_trials(results: list[dict], seeds: list[int], config: DetectionBenchConfig,
                               workers: int, reference_ms: float | None = None) -> dict:
    """The benchmark's JSON object from the trials done, which may be fewer than `seeds` (an interrupt).

    ``partial`` says whether every seed ran; ``seeds_done`` lists those that
    did. With no trial done the scores are None.
    """
    stats = aggregate(
        TrialScore(r["coverage"], r["false_negative"], r["false_positive"], r["iou"]) for r in results
    ) if results else None
    return {
        "method": method_label(config.flow, config.refine, config.effective_fallback_flow),
        "trials": len(results),
        "partial": len(results) < len(seeds),
        "trials_requested": len(seeds),
        "seeds": seeds,
        "seeds_done": [r["seed"] for r in results],
        **_timing_summary(results, reference_ms),
        "dr": stats.dr if stats else None,
        "afn": stats.afn if stats else None,
        "afp": stats.afp if stats else None,
        "mean_iou": stats.mean_iou if stats else None,
        "workers": workers,
        "image_size": [config.image_height, config.image_width],
        "config": config.describe(),
        "machine": machine_record(),
        "per_trial": results,
    }
