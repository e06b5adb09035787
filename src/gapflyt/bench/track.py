"""Tracking benchmark: the paper's Table III on seeded approach sequences.

A trial renders a random scene, flies the detection scan and runs TS²P on it
exactly as the detection benchmark does (:func:`.detect.render_trial_scan`),
then flies towards the gap from the scan's reference pose (forward motion
with small lateral and vertical sway and a little attitude jitter) and
tracks the detected opening with each method on the same frames. Every
frame carries ground truth: the true opening and the true safe point, the
median of the true opening (of its visible part once it outgrows the image).

Theoretical maximum speed (the paper's way)
    The paper bounds the speed so that the motion parallax between the wall
    (Z_F ≈ 2.6 m) and the background (Z_B ≈ 5.7 m) stays within one pixel per
    processing interval t (a tracker is assumed to fail beyond one pixel of
    blur). A sideways displacement ``v t`` shifts the two depths by
    ``f v t / Z_F`` and ``f v t / Z_B`` pixels, so::

        v_max = (1 px) * Z_F * Z_B / (f * (Z_B - Z_F) * t)

    with f the focal length in pixels. (Table III's pairs 40 ms / 0.40 m/s,
    8.3 ms / 1.92 m/s, 5 ms / 3.2 m/s, 2 ms / 8 m/s all give ``v t = 16 mm``,
    which with these depths is f ≈ 300 px; here f is the benchmark camera's.)
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from gapflyt._shared.limits import MAX_SEQUENCE_FRAMES, check_count, check_image_size, check_sequence_size
from gapflyt._shared.validation import check_instance
from gapflyt.bench.detect import DetectionBenchConfig, render_trial_scan, trial_detection_params
from gapflyt.bench.executor import run_trials, seed_list
from gapflyt.bench.record import machine_record
from gapflyt.constants import CAMERA_FRAME_RATE_HZ
from gapflyt.errors import GapflytError, InvalidInputError, NoGapFoundError

__all__ = [
    "TRACK_METHODS",
    "METHOD_LABELS",
    "VMAX_FORMULA",
    "TrackBenchConfig",
    "TrackSequence",
    "render_track_sequence",
    "make_tracker",
    "iter_tracker",
    "run_tracker",
    "summarize_track",
    "count_track_losses",
    "theoretical_max_speed",
    "track_trial",
    "run_track_benchmark",
]

#: Methods of the benchmark, in the order of the table.
TRACK_METHODS = ("klt", "fast", "orb", "sift", "gms")
METHOD_LABELS = {
    "klt": "KLT + FOE (ours)",
    "fast": "FAST+BRIEF",
    "orb": "ORB",
    "sift": "SIFT",
    "gms": "GMS (ORB)",
}
VMAX_FORMULA = "v_max = 1 px * Z_F * Z_B / (f * (Z_B - Z_F) * t_frame)"
#: The paper's nominal depths for the theoretical maximum speed, metres.
PAPER_Z_FOREGROUND_M = 2.6
PAPER_Z_BACKGROUND_M = 5.7

#: CSV columns of :func:`run_tracker`'s records, in order.
FRAME_COLUMNS = (
    "frame", "time_s", "x_s", "y_s", "true_x_s", "true_y_s", "error_px",
    "n_foreground_corners", "n_background_corners", "reset_foreground", "reset_background", "state",
)


@dataclass(frozen=True)
class TrackBenchConfig:
    """Everything a tracking trial depends on besides its seed.

    Attributes
    ----------
    scan : DetectionBenchConfig
        Scene, scan and detection settings (image size, flow, refinement, noise).
    n_frames : int
        Frames of the approach, the detection's reference frame included (>= 2).
    fps : float
        Frame rate, Hz.
    approach_fraction : float
        Fraction of the initial wall distance Z_F flown during the sequence,
        in (0, 0.9]; the image of the gap grows by ``1 / (1 - fraction)``.
    lateral_amplitude_m, vertical_amplitude_m : float
        Sway amplitudes, metres.
    rotation_noise_deg : float
        Attitude jitter per axis, degrees.
    sway_frequency_hz : float
    loss_error_fraction : float
        A frame whose safe-point error exceeds this fraction of the image
        diagonal counts as lost (35 px at 384x576), like a frame the tracker
        itself reports LOST.
    """

    scan: DetectionBenchConfig = field(default_factory=DetectionBenchConfig)
    n_frames: int = 60
    fps: float = CAMERA_FRAME_RATE_HZ
    approach_fraction: float = 0.5
    lateral_amplitude_m: float = 0.05
    vertical_amplitude_m: float = 0.03
    rotation_noise_deg: float = 0.2
    sway_frequency_hz: float = 0.5
    loss_error_fraction: float = 0.05

    def __post_init__(self):
        check_instance(self.scan, "scan", DetectionBenchConfig)
        # The approach is rendered frame by frame as it is tracked, so only the frame count bounds the
        # time; the benchmark, which keeps its frames for every method, bounds frames × pixels too.
        check_image_size(self.scan.image_width, self.scan.image_height, "scan.image_width × scan.image_height")
        check_count(self.n_frames, "n_frames", 2, MAX_SEQUENCE_FRAMES)
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InvalidInputError(f"fps must be > 0, got {self.fps}")
        if not 0 < self.approach_fraction <= 0.9:
            raise InvalidInputError(f"approach_fraction must lie in (0, 0.9], got {self.approach_fraction}")
        if not self.loss_error_fraction > 0:
            raise InvalidInputError(f"loss_error_fraction must be > 0, got {self.loss_error_fraction}")

    def describe(self) -> dict:
        d = asdict(self)
        d["scan"] = self.scan.describe()
        return d


@dataclass(frozen=True)
class TrackSequence:
    """A detected gap and the approach that follows, with ground truth.

    Attributes
    ----------
    seed : int
    reference : gapflyt.sim.approach.ApproachFrame
        Frame 0: the scan's reference frame (where the gap was detected), its
        true opening and safe point.
    approach : gapflyt.sim.approach.ApproachFrames
        Frames 1.. of the approach, rendered when asked for (:meth:`frame`):
        memory does not grow with their number.
    detection : gapflyt.detect.Detection
    z_foreground_m, z_background_m : float
        Distances of the walls from the reference pose along the optical axis.
    focal_px : float
        Horizontal focal length of the camera, px.
    fps : float
    speed_mps : float
        Forward speed of the approach.
    """

    seed: int
    reference: object
    approach: object
    detection: object
    z_foreground_m: float
    z_background_m: float
    focal_px: float
    fps: float
    speed_mps: float

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the frames, px."""
        return self.reference.gap_mask.shape

    @property
    def n_frames(self) -> int:
        """Frames of the sequence, the reference included."""
        return 1 + len(self.approach)

    def frame(self, k: int):
        """Frame `k` (an :class:`~gapflyt.sim.approach.ApproachFrame`); 0 is the reference."""
        return self.reference if k == 0 else self.approach[k - 1]


def _depth_along_axis(wall, pose) -> float:
    return float(np.dot(wall.center - pose.position, pose.rotation[:, 2]))


def render_track_sequence(seed: int, config: TrackBenchConfig | None = None, keep_frames: bool = False
                          ) -> TrackSequence:
    """Scan, detect and set up the approach of one seeded trial.

    The scan is rendered and detected at once; the approach's frames are
    rendered when :meth:`TrackSequence.frame` asks for them, and kept for
    later calls only with `keep_frames` (several trackers on one sequence).

    Raises
    ------
    NoGapFoundError
        If TS²P finds no gap in the scan or refuses it (e.g. it sees no
        motion); the reason is in the message.
    InvalidInputError
        For bad settings.
    """
    from gapflyt import sim
    from gapflyt.perception.detect import detect_gap
    from gapflyt.sim.approach import ApproachFrame, ApproachFrames, approach_poses

    config = config or TrackBenchConfig()
    scene, frames, ref_index = render_trial_scan(seed, config.scan)
    reference = frames[ref_index]
    others = [f.image for i, f in enumerate(frames) if i != ref_index]
    try:
        det = detect_gap(reference.image, others, trial_detection_params(scene, frames, ref_index, config.scan))
    except InvalidInputError as exc:
        # The scene is valid by construction: a refusal is the detector's failure.
        raise NoGapFoundError(f"no gap found in the scan of seed {seed}: refused: {exc}") from exc
    if not det.found:
        raise NoGapFoundError(f"no gap found in the scan of seed {seed}: {det.reason}")
    z_f = _depth_along_axis(scene.foreground, reference.pose)
    z_b = _depth_along_axis(scene.background, reference.pose)
    duration_s = (config.n_frames - 1) / config.fps
    speed = config.approach_fraction * z_f / duration_s
    poses = approach_poses(
        reference.pose, config.n_frames, speed, config.fps, config.lateral_amplitude_m,
        config.vertical_amplitude_m, config.rotation_noise_deg, seed,
        sway_frequency_hz=config.sway_frequency_hz,
    )
    # The sway starts at a random phase; shift the path so that frame 0 is
    # the reference pose itself, where the opening was detected.
    shift = reference.pose.position - poses[0].position
    poses = [sim.Pose(p.position + shift, p.rotation) for p in poses]
    effects = sim.Effects(noise_sigma=config.scan.noise_sigma)
    approach = ApproachFrames(scene, reference.camera, poses[1:], seed=seed + 1000, effects=effects,
                              keep=keep_frames)
    ys, xs = np.nonzero(reference.gap_mask)
    true0 = (float(np.median(xs)), float(np.median(ys)))
    return TrackSequence(
        seed=seed,
        reference=ApproachFrame(reference.image, reference.gap_mask, true0),
        approach=approach,
        detection=det,
        z_foreground_m=z_f,
        z_background_m=z_b,
        focal_px=float(reference.camera.fx),
        fps=config.fps,
        speed_mps=speed,
    )


def make_tracker(method: str, reference_image, opening, fps: float = CAMERA_FRAME_RATE_HZ):
    """A tracker of `method` (one of :data:`TRACK_METHODS`) started on the detection."""
    from gapflyt.track.matching import FeatureMatchTracker
    from gapflyt.track.tracker import GapTracker

    if method == "klt":
        return GapTracker(reference_image, opening, fps=fps)
    if method not in TRACK_METHODS:
        raise InvalidInputError(f"unknown tracking method {method!r}; valid: {', '.join(TRACK_METHODS)}")
    return FeatureMatchTracker(reference_image, opening, method=method, fps=fps)


def iter_tracker(tracker, sequence: TrackSequence):
    """Track `sequence` frame by frame: yield ``(frame, step, record)`` for each, frame 0 included.

    Each frame is rendered when it is reached (unless the sequence keeps
    its frames), so memory does not grow with the sequence's length.
    `record` has the keys of :func:`run_tracker`'s records.
    """
    from gapflyt.track.tracker import TrackState

    def record(k: int, frame, step, ms: float, cpu_ms: float) -> dict:
        x, y = step.safe_point_filtered
        tx, ty = frame.safe_point
        return {
            "frame": k, "time_s": k / sequence.fps, "x_s": x, "y_s": y,
            "true_x_s": float(tx), "true_y_s": float(ty), "error_px": float(math.hypot(x - tx, y - ty)),
            "n_foreground_corners": step.n_foreground, "n_background_corners": step.n_background,
            "reset_foreground": bool(step.reset_foreground), "reset_background": bool(step.reset_background),
            "state": step.state.name, "ms": ms, "cpu_ms": cpu_ms, "lost": step.state is TrackState.LOST,
        }

    yield sequence.reference, tracker.last_step, record(0, sequence.reference, tracker.last_step, math.nan, math.nan)
    for k in range(1, sequence.n_frames):
        frame = sequence.frame(k)
        t0, c0 = time.perf_counter(), time.thread_time()
        step = tracker.step(frame.image)
        cpu_ms = (time.thread_time() - c0) * 1e3
        ms = (time.perf_counter() - t0) * 1e3
        yield frame, step, record(k, frame, step, ms, cpu_ms)


def run_tracker(tracker, sequence: TrackSequence) -> list[dict]:
    """Track `sequence` from frame 1 on; one record per frame (frame 0 included).

    Parameters
    ----------
    tracker : GapTracker
        Started on ``sequence.reference.image``.
    sequence : TrackSequence

    Returns
    -------
    list of dict
        Keys :data:`FRAME_COLUMNS` plus ``ms`` and ``cpu_ms``, the wall and
        thread CPU time of the step (NaN for frame 0; on a shared machine the
        CPU time is the steadier of the two), and ``lost``, whether the
        tracker reported LOST.
    """
    return [record for _, _, record in iter_tracker(tracker, sequence)]


def count_track_losses(records: list[dict], loss_threshold_px: float) -> tuple[int, int]:
    """``(losses, lost_frames)``: runs of lost frames and their total length.

    A frame is lost when the tracker says LOST or its safe-point error
    exceeds `loss_threshold_px`; each maximal run of lost frames is one loss.
    """
    lost = [r["lost"] or r["error_px"] > loss_threshold_px for r in records[1:]]
    losses = sum(1 for i, x in enumerate(lost) if x and (i == 0 or not lost[i - 1]))
    return losses, int(sum(lost))


def summarize_track(records: list[dict], loss_threshold_px: float) -> dict:
    """Per-sequence summary: error statistics over the tracked frames, losses, resets, time."""
    tracked = [r for r in records[1:] if math.isfinite(r["error_px"])]
    errors = np.array([r["error_px"] for r in tracked])
    losses, lost_frames = count_track_losses(records, loss_threshold_px)
    return {
        "frames": len(records),
        "err_median_px": float(np.median(errors)) if len(errors) else float("nan"),
        "err_p95_px": float(np.percentile(errors, 95)) if len(errors) else float("nan"),
        "err_max_px": float(errors.max()) if len(errors) else float("nan"),
        "err_detection_px": records[0]["error_px"],
        "median_ms": float(np.median([r["ms"] for r in records[1:]])),
        "median_cpu_ms": float(np.median([r["cpu_ms"] for r in records[1:]])),
        "track_losses": losses,
        "lost_frames": lost_frames,
        "resets_foreground": sum(r["reset_foreground"] for r in records),
        "resets_background": sum(r["reset_background"] for r in records),
    }


def theoretical_max_speed(
    t_frame_s: float, focal_px: float, z_foreground_m: float = PAPER_Z_FOREGROUND_M,
    z_background_m: float = PAPER_Z_BACKGROUND_M, parallax_px: float = 1.0,
) -> float:
    """:data:`VMAX_FORMULA`: the speed at which the F–B parallax per frame is `parallax_px`, m/s."""
    if not (t_frame_s > 0 and focal_px > 0 and z_background_m > z_foreground_m > 0):
        raise InvalidInputError(
            f"need t_frame_s > 0, focal_px > 0 and Z_B > Z_F > 0, got {t_frame_s}, {focal_px}, "
            f"{z_foreground_m}, {z_background_m}"
        )
    return parallax_px * z_foreground_m * z_background_m / (
        focal_px * (z_background_m - z_foreground_m) * t_frame_s
    )


def check_methods(methods) -> tuple[str, ...]:
    """`methods` as a tuple of names from :data:`TRACK_METHODS` (one name alone is accepted).

    Raises
    ------
    InvalidInputError
        For None, an empty sequence, or an unknown name.
    """
    if isinstance(methods, str):
        methods = (methods,)
    if methods is None or not hasattr(methods, "__iter__"):
        raise InvalidInputError(f"methods must be a sequence of names from {', '.join(TRACK_METHODS)}, "
                                f"got {methods!r}")
    methods = tuple(methods)
    if not methods:
        raise InvalidInputError("methods is empty: name at least one tracking method")
    for m in methods:
        if m not in TRACK_METHODS:
            raise InvalidInputError(f"unknown tracking method {m!r}; valid: {', '.join(TRACK_METHODS)}")
    return methods


def track_trial(seed: int, config: TrackBenchConfig, methods=TRACK_METHODS) -> dict:
    """One seeded sequence tracked by every method; JSON-ready dict.

    Keys: ``seed``, ``found`` (detection), ``reason``, and per method under
    ``methods``: the :func:`summarize_track` summary plus the per-frame
    ``ms`` and ``error_px`` lists (for pooled statistics).
    """
    try:
        # Each method tracks the same frames: render them once.
        seq = render_track_sequence(seed, config, keep_frames=len(methods) > 1)
    except NoGapFoundError as exc:
        return {"seed": seed, "found": False, "reason": str(exc), "methods": {}}
    diag = math.hypot(*seq.shape)
    out = {
        "seed": seed, "found": True, "reason": "", "z_foreground_m": seq.z_foreground_m,
        "z_background_m": seq.z_background_m, "speed_mps": seq.speed_mps, "focal_px": seq.focal_px,
        "methods": {},
    }
    for method in methods:
        try:
            tracker = make_tracker(method, seq.reference.image, seq.detection.opening, seq.fps)
        except GapflytError as exc:
            # E.g. no features on the detected opening's rim: the whole sequence is lost.
            n = seq.n_frames - 1
            out["methods"][method] = {
                "failed": str(exc), "track_losses": 1, "lost_frames": n, "frames": n + 1,
                "ms": [], "cpu_ms": [], "error_px": [float("nan")] * n,
            }
            continue
        records = run_tracker(tracker, seq)
        summary = summarize_track(records, config.loss_error_fraction * diag)
        summary["ms"] = [r["ms"] for r in records[1:]]
        summary["cpu_ms"] = [r["cpu_ms"] for r in records[1:]]
        summary["error_px"] = [r["error_px"] for r in records[1:]]
        out["methods"][method] = summary
    return out


def run_track_benchmark(
    sequences: int = 8,
    first_seed: int = 0,
    config: TrackBenchConfig | None = None,
    methods=TRACK_METHODS,
    workers: int = 1,
    on_result=None,
) -> dict:
    """Run the benchmark; returns the JSON object the CLI prints and writes.

    Keys: ``rows`` (one per method: ``method``, ``label``, ``median_ms``
    (wall), ``median_cpu_ms`` (thread CPU), ``p90_ms``,
    ``err_median_px``, ``err_p95_px``, ``track_losses``, ``lost_frames``,
    ``vmax_mps``, ``sequences``), ``seeds``, ``detection_failures``,
    ``vmax_formula``, ``vmax_parameters``, ``config``, ``machine`` and the
    per-sequence summaries under ``per_sequence``. Statistics pool the
    tracked frames of all sequences whose gap was detected.
    """
    config = check_instance(TrackBenchConfig() if config is None else config, "config", TrackBenchConfig)
    methods = check_methods(methods)
    # Frames × pixels bounded: a sequence's frames are kept for all its methods.
    check_sequence_size(config.n_frames, config.scan.image_width, config.scan.image_height, "n_frames",
                        "scan.image_width × scan.image_height")
    seeds = seed_list(first_seed, sequences)
    trial = functools.partial(track_trial, config=config, methods=methods)
    results = run_trials(trial, seeds, workers=workers, on_result=on_result)
    found = [r for r in results if r["found"]]
    from gapflyt.geometry.camera import PinholeCamera

    focal = PinholeCamera.from_hfov(
        width=config.scan.image_width, height=config.scan.image_height, hfov_deg=config.scan.hfov_deg
    ).fx
    rows = []
    for m in methods:
        ms = np.concatenate([r["methods"][m]["ms"] for r in found]) if found else np.array([])
        cpu = np.concatenate([r["methods"][m]["cpu_ms"] for r in found]) if found else np.array([])
        err = np.concatenate([r["methods"][m]["error_px"] for r in found]) if found else np.array([])
        err = err[np.isfinite(err)]
        median_ms = float(np.median(ms)) if len(ms) else float("nan")
        rows.append({
            "method": m,
            "label": METHOD_LABELS[m],
            "median_ms": median_ms,
            "median_cpu_ms": float(np.median(cpu)) if len(cpu) else float("nan"),
            "p90_ms": float(np.percentile(ms, 90)) if len(ms) else float("nan"),
            "err_median_px": float(np.median(err)) if len(err) else float("nan"),
            "err_p95_px": float(np.percentile(err, 95)) if len(err) else float("nan"),
            "track_losses": int(sum(r["methods"][m]["track_losses"] for r in found)),
            "lost_frames": int(sum(r["methods"][m]["lost_frames"] for r in found)),
            "vmax_mps": theoretical_max_speed(median_ms / 1e3, focal) if len(ms) else float("nan"),
            "sequences": len(found),
        })
    per_sequence = [
        {**{k: v for k, v in r.items() if k != "methods"},
         "methods": {m: {k: v for k, v in s.items() if k not in ("ms", "cpu_ms", "error_px")}
                     for m, s in r["methods"].items()}}
        for r in results
    ]
    return {
        "rows": rows,
        "sequences": sequences,
        "seeds": seeds,
        "detection_failures": [r["seed"] for r in results if not r["found"]],
        "vmax_formula": VMAX_FORMULA,
        "vmax_parameters": {
            "z_foreground_m": PAPER_Z_FOREGROUND_M, "z_background_m": PAPER_Z_BACKGROUND_M,
            "focal_px": focal, "parallax_px": 1.0, "t_frame": "median_ms of the row",
        },
        "loss_threshold_px": config.loss_error_fraction * math.hypot(
            config.scan.image_height, config.scan.image_width),
        "workers": workers,
        "image_size": [config.scan.image_height, config.scan.image_width],
        "config": config.describe(),
        "machine": machine_record(),
        "per_sequence": per_sequence,
    }
