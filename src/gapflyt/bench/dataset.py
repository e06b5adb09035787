"""Score detection on any folder of labelled scenes (the scene format of ``../shared/README.md``).

A *labelled scene* is a folder holding its frames, one 8-bit mask per gap
(255 inside the opening) and a ``scene.json``::

    reference             the frame whose openings are labelled
    scan                  the other frames, in scan order
    expect                "gap", "partial" (the gap runs out of the image) or "none"
    gaps                  one mask file per gap, in the reference frame
    main_gap              the largest gap, the one to fly through
    gaps_touching_border  the gaps that touch the image border
    camera, depths_m, camera_positions_m, what   (optional)

A folder of scenes may list them in an ``index.json`` (``[{"name", "expect",
"what"}, ...]``); without one, every sub-folder holding a ``scene.json`` is a
scene, in name order, and a folder that itself holds a ``scene.json`` is a
dataset of one.

How a scene is judged
---------------------
``gap``
    The paper's criterion on the main gap G: coverage ``|G ∩ O| / |G| >= 0.75``,
    and little outside every gap: ``|O \\ ∪ gaps| / |G| <= MAX_OUTSIDE_FRACTION``
    (a detection of another gap is not a false positive, but it does not
    cover the main one).
``none``
    The right answer is "no gap" (exit 3).
``partial``
    Exit 3, or an opening that lies inside the gaps touching the border:
    ``|O \\ ∪ touching gaps| <= MAX_OUTSIDE_FRACTION * |O|``.

Over the ``gap`` scenes, DR, AFN and AFP follow the paper
(:mod:`gapflyt.perception.metrics`) on the main gap, except that AFP counts
the pixels outside *every* gap.

References
----------
Sanket et al., "GapFlyt", IEEE RA-L 3(4), 2018, Sec. IV (DR, AFN, AFP).
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gapflyt._shared.imagefiles import read_image
from gapflyt.bench.executor import TrialsInterrupted, run_trials
from gapflyt.bench.record import machine_record
from gapflyt.errors import InvalidInputError
from gapflyt.perception.detect import DetectionParams, detect_gap
from gapflyt.perception.metrics import DETECTION_COVERAGE_THRESHOLD

__all__ = [
    "EXPECTATIONS", "MAX_OUTSIDE_FRACTION", "EXIT_FOUND", "EXIT_BAD_INPUT", "EXIT_NO_GAP",
    "LabelledScene", "SceneScore", "checked_scenes", "detect_exit_class", "list_scenes", "load_labelled_scene",
    "params_record", "run_scene_trials", "score_scene",
    "run_dataset_benchmark", "summarise", "write_labelled_scene",
]

#: What a scene may expect.
EXPECTATIONS = ("gap", "partial", "none")

#: Pixels outside every gap that a passing detection may hold, as a fraction
#: of the main gap's area (``gap`` scenes) or of the opening (``partial``).
#: The hand-drawn labels are accurate to a few pixels, so a sliver of the
#: wall along the contour must not fail a scene.
MAX_OUTSIDE_FRACTION = 0.10

#: Exit classes, as the CLI's ``gapflyt detect`` reports them.
EXIT_FOUND, EXIT_BAD_INPUT, EXIT_NO_GAP = 0, 2, 3

SCENE_JSON = "scene.json"
INDEX_JSON = "index.json"


@dataclass(frozen=True, eq=False)
class LabelledScene:
    """One labelled scan, read by :func:`load_labelled_scene`.

    Attributes
    ----------
    name : str
    path : Path
        The scene's folder.
    expect : {"gap", "partial", "none"}
    reference : ndarray of uint8, shape (H, W, 3) or (H, W)
    scan : list of ndarray of uint8
        The other frames, in scan order, the same size as `reference`.
    gaps : list of ndarray of bool, shape (H, W)
        One mask per labelled gap.
    main_gap : int or None
        Index into `gaps` of the gap to fly through (None on ``none`` scenes).
    touching_border : tuple of int
        Indices into `gaps` of the gaps that touch the image border.
    what : str
        What makes the scene hard.
    metadata : dict
        The whole ``scene.json``.
    """

    name: str
    path: Path
    expect: str
    reference: np.ndarray
    scan: list
    gaps: list
    main_gap: int | None
    touching_border: tuple
    what: str
    metadata: dict


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"cannot read {path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{path} is not valid JSON: {exc}") from None


def list_scenes(root) -> list[Path]:
    """The scene folders of the dataset `root`, in the order of its ``index.json`` or by name.

    Raises
    ------
    InvalidInputError
        If `root` is not a folder, lists a scene that does not exist, or holds no scene.
    """
    root = Path(root)
    if not root.is_dir():
        raise InvalidInputError(f"dataset folder not found: {root}")
    if (root / SCENE_JSON).is_file():
        return [root]
    if (root / INDEX_JSON).is_file():
        entries = _read_json(root / INDEX_JSON)
        if not isinstance(entries, list) or not all(isinstance(e, dict) and "name" in e for e in entries):
            raise InvalidInputError(f"{root / INDEX_JSON} must be a list of objects with a 'name'")
        scenes = [root / str(e["name"]) for e in entries]
        missing = [s.name for s in scenes if not (s / SCENE_JSON).is_file()]
        if missing:
            raise InvalidInputError(f"{root / INDEX_JSON} lists scenes without a {SCENE_JSON}: {', '.join(missing)}")
        return scenes
    scenes = sorted(p for p in root.iterdir() if (p / SCENE_JSON).is_file())
    if not scenes:
        raise InvalidInputError(f"no scene in {root}: expected sub-folders holding a {SCENE_JSON}")
    return scenes


def _read_mask(path: Path, shape: tuple[int, int]) -> np.ndarray:
    mask = read_image(path)
    if mask.ndim == 3:
        mask = mask[..., 0]
    if mask.shape != shape:
        raise InvalidInputError(
            f"gap mask {path.name} is {mask.shape[1]}×{mask.shape[0]}, the frames {shape[1]}×{shape[0]}")
    return mask > 127


def _field(meta: dict, key: str, path: Path, kind=str):
    if key not in meta:
        raise InvalidInputError(f"{path} has no '{key}' field")
    value = meta[key]
    if not isinstance(value, kind):
        raise InvalidInputError(f"'{key}' in {path} must be a {kind.__name__}, got {type(value).__name__}")
    return value


def load_labelled_scene(folder) -> LabelledScene:
    """Read one scene folder: frames, gap masks and ``scene.json``.

    Raises
    ------
    InvalidInputError
        For a missing or malformed field, a missing file, frames of different
        sizes, or a mask whose size differs from the frames.
    """
    folder = Path(folder)
    meta_path = folder / SCENE_JSON
    meta = _read_json(meta_path)
    if not isinstance(meta, dict):
        raise InvalidInputError(f"{meta_path} must hold a JSON object")
    expect = _field(meta, "expect", meta_path)
    if expect not in EXPECTATIONS:
        raise InvalidInputError(f"'expect' in {meta_path} must be one of {', '.join(EXPECTATIONS)}, got {expect!r}")
    reference = read_image(folder / _field(meta, "reference", meta_path))
    scan = [read_image(folder / str(name)) for name in _field(meta, "scan", meta_path, list)]
    for name, frame in zip(meta["scan"], scan):
        if frame.shape[:2] != reference.shape[:2]:
            raise InvalidInputError(f"frame {name} of {folder.name} differs in size from the reference")
    gap_names = [str(g) for g in meta.get("gaps", [])]
    gaps = [_read_mask(folder / g, reference.shape[:2]) for g in gap_names]
    main = meta.get("main_gap")
    if main is not None and main not in gap_names:
        raise InvalidInputError(f"main_gap {main!r} of {meta_path} is not one of its gaps")
    if expect != "none" and main is None:
        raise InvalidInputError(f"{meta_path} expects a gap but names no main_gap")
    touching = tuple(gap_names.index(g) for g in meta.get("gaps_touching_border", []) if g in gap_names)
    return LabelledScene(
        name=str(meta.get("name", folder.name)), path=folder, expect=expect, reference=reference, scan=scan,
        gaps=gaps, main_gap=None if main is None else gap_names.index(main), touching_border=touching,
        what=str(meta.get("what", "")), metadata=meta,
    )


def write_labelled_scene(folder, reference, scan: Sequence, gaps: Sequence, *, expect: str,
                         main_gap: int | None = 0, touching_border: Sequence[int] = (), name: str | None = None,
                         what: str = "", extra: dict | None = None) -> Path:
    """Write one scene in the labelled-scene format (frames and masks as PNG, then ``scene.json``).

    Parameters
    ----------
    folder : path
        Created if needed; files of an earlier scene there are overwritten.
    reference : ndarray of uint8, shape (H, W, 3) or (H, W)
    scan : sequence of ndarray of uint8
        The other frames, in scan order.
    gaps : sequence of ndarray of bool, shape (H, W)
    expect : {"gap", "partial", "none"}
    main_gap : int or None
        Index into `gaps` of the main gap.
    touching_border : sequence of int
        Indices into `gaps` of the gaps that touch the border.
    name, what : str
    extra : dict, optional
        Further ``scene.json`` fields (``camera``, ``depths_m``, ...).

    Returns
    -------
    Path
        The folder.
    """
    from gapflyt._shared.imagefiles import write_mask_png
    from gapflyt._shared.jsonio import write_json
    from gapflyt.viz.detection import save_png

    if expect not in EXPECTATIONS:
        raise InvalidInputError(f"expect must be one of {', '.join(EXPECTATIONS)}, got {expect!r}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = [f"frame_{i}.png" for i in range(len(scan) + 1)]
    for file_name, image in zip(names, [reference, *scan]):
        save_png(folder / file_name, image)
    gap_names = [f"gap_{i}.png" for i in range(len(gaps))]
    for file_name, mask in zip(gap_names, gaps):
        write_mask_png(folder / file_name, mask)
    meta = {
        "name": name or folder.name, "reference": names[0], "scan": names[1:], "expect": expect,
        "gaps": gap_names, "main_gap": None if main_gap is None else gap_names[main_gap],
        "gaps_touching_border": [gap_names[i] for i in touching_border], "what": what, **(extra or {}),
    }
    write_json(folder / SCENE_JSON, meta)
    return folder


@dataclass(frozen=True)
class SceneScore:
    """How one scene went; areas in pixels, fractions as the module docstring defines them."""

    name: str
    expect: str
    exit_class: int
    reason: str
    passed: bool
    coverage: float | None
    outside_px: int
    outside_fraction: float | None
    iou: float | None
    opening_px: int
    ms: float

    def row(self) -> dict:
        """JSON-ready dict of the score."""
        return dict(self.__dict__)


def _union(masks: Sequence[np.ndarray], shape) -> np.ndarray:
    out = np.zeros(shape, bool)
    for m in masks:
        out |= m
    return out


def score_scene(scene: LabelledScene, opening: np.ndarray | None, exit_class: int, *, reason: str = "",
                ms: float = 0.0) -> SceneScore:
    """Judge a detection result on `scene` (see the module docstring for the rules).

    Parameters
    ----------
    scene : LabelledScene
    opening : ndarray of bool, shape (H, W), or None
        The main opening the detector reported (None or empty when it found none).
    exit_class : {0, 2, 3}
        Found, bad input, or no gap.
    reason : str
        The detector's reason when it found nothing.
    ms : float
        Detection time, milliseconds.
    """
    shape = scene.reference.shape[:2]
    o = np.zeros(shape, bool) if opening is None else np.asarray(opening, bool)
    if o.shape != shape:
        raise InvalidInputError(f"opening is {o.shape[1]}×{o.shape[0]}, the scene {shape[1]}×{shape[0]}")
    outside = int(np.count_nonzero(o & ~_union(scene.gaps, shape)))
    coverage = iou = fraction = None
    passed = False
    if scene.main_gap is not None:
        g = scene.gaps[scene.main_gap]
        g_area = max(int(g.sum()), 1)
        inter = int(np.count_nonzero(g & o))
        coverage, fraction = inter / g_area, outside / g_area
        iou = inter / max(int(np.count_nonzero(g | o)), 1)
    if scene.expect == "gap":
        passed = exit_class == EXIT_FOUND and coverage >= DETECTION_COVERAGE_THRESHOLD \
            and fraction <= MAX_OUTSIDE_FRACTION
    elif scene.expect == "none":
        passed = exit_class == EXIT_NO_GAP
    else:
        off_border_gaps = int(np.count_nonzero(o & ~_union([scene.gaps[i] for i in scene.touching_border], shape)))
        passed = exit_class == EXIT_NO_GAP or (
            exit_class == EXIT_FOUND and off_border_gaps <= MAX_OUTSIDE_FRACTION * max(int(o.sum()), 1))
    return SceneScore(scene.name, scene.expect, int(exit_class), reason, bool(passed), coverage, outside, fraction,
                      iou, int(o.sum()), float(ms))


def detect_exit_class(reference, scan: Sequence, params: DetectionParams, *, max_workers: int = 1
                      ) -> tuple[np.ndarray | None, int, str, float]:
    """Run detection as ``gapflyt detect`` would: (opening or None, exit class, reason, milliseconds).

    A refusal (:class:`InvalidInputError`) is exit 2, no opening exit 3.
    """
    t0 = time.perf_counter()
    try:
        det = detect_gap(reference, scan, params, max_workers=max_workers)
    except InvalidInputError as exc:
        return None, EXIT_BAD_INPUT, str(exc), 1e3 * (time.perf_counter() - t0)
    ms = 1e3 * (time.perf_counter() - t0)
    if not det.found:
        return None, EXIT_NO_GAP, det.reason, ms
    return det.opening, EXIT_FOUND, "", ms


def _detect_scene(folder: Path, params: DetectionParams) -> tuple[LabelledScene, np.ndarray | None, int, str, float]:
    scene = load_labelled_scene(folder)
    return (scene, *detect_exit_class(scene.reference, scene.scan, params))


def _scene_trial(index: int, *, folders: tuple, params: DetectionParams) -> dict:
    scene, opening, exit_class, reason, ms = _detect_scene(Path(folders[index]), params)
    return score_scene(scene, opening, exit_class, reason=reason, ms=ms).row()


def _mean(values) -> float | None:
    values = list(values)
    return float(np.mean(values)) if values else None


def summarise(rows: Sequence[dict]) -> dict:
    """Totals over scored scenes: counts, and DR/AFN/AFP over the ``gap`` scenes."""
    gap_rows = [r for r in rows if r["expect"] == "gap"]
    hits = [r for r in gap_rows if r["exit_class"] == EXIT_FOUND and r["coverage"] >= DETECTION_COVERAGE_THRESHOLD]
    return {
        "scenes": len(rows),
        "passed": sum(r["passed"] for r in rows),
        "gap_scenes": len(gap_rows),
        "dr": len(hits) / len(gap_rows) if gap_rows else None,
        "afn": _mean(1.0 - r["coverage"] for r in hits),
        "afp": _mean(r["outside_fraction"] for r in hits),
        "none_scenes": sum(r["expect"] == "none" for r in rows),
        "none_correct": sum(r["passed"] for r in rows if r["expect"] == "none"),
        "partial_scenes": sum(r["expect"] == "partial" for r in rows),
        "partial_correct": sum(r["passed"] for r in rows if r["expect"] == "partial"),
        "median_ms": float(np.median([r["ms"] for r in rows])) if rows else None,
    }


def run_dataset_benchmark(root, params: DetectionParams | None = None, *, workers: int = 1,
                          on_result: Callable[[dict], None] | None = None) -> dict:
    """Detect and score every scene of the dataset `root`.

    Parameters
    ----------
    root : path
        A folder of scenes (or one scene folder).
    params : DetectionParams, optional
        Detection parameters (default: the default preset).
    workers : int
        Parallel worker processes.
    on_result : callable, optional
        Called with each scene's row as it arrives.

    Returns
    -------
    dict
        ``scenes``, ``passed``, ``dr``, ``afn``, ``afp``, ``none_correct``,
        ``partial_correct`` (counts where not fractions), further totals,
        ``rows`` (one per scene, in dataset order), ``dataset``, ``params``
        and ``machine``.
    """
    params, folders = checked_scenes(root, params)
    trial = functools.partial(_scene_trial, folders=folders, params=params)
    return run_scene_trials(trial, root, folders, params, summarise, workers=workers, on_result=on_result)


def checked_scenes(root, params: DetectionParams | None) -> tuple[DetectionParams, tuple[str, ...]]:
    """(`params`, or the default preset, and the scene folders of `root`), every scene loaded once.

    Raises
    ------
    InvalidInputError
        When `params` is not a DetectionParams, `root` holds no scene, or a scene is malformed: before any
        detection runs.
    """
    params = params if params is not None else DetectionParams()
    if not isinstance(params, DetectionParams):
        raise InvalidInputError(f"params must be a DetectionParams, got {type(params).__name__}")
    folders = tuple(str(p) for p in list_scenes(root))
    for folder in folders:
        load_labelled_scene(folder)
    return params, folders


def run_scene_trials(trial: Callable[[int], dict], root, folders: Sequence[str], params: DetectionParams,
                     totals: Callable[[list[dict]], dict], *, workers: int = 1,
                     on_result: Callable[[dict], None] | None = None) -> dict:
    """``trial(k)`` for every scene ``folders[k]`` of `root`: ``totals(rows)`` with the rows and their record.

    The record is ``rows``, ``dataset``, ``trials``, ``trials_requested``, ``partial``, ``params``,
    ``workers`` and ``machine``. Interrupted, the exception carries the record of the scenes done
    (``partial`` true), as every benchmark's does (:mod:`gapflyt.bench.executor`).
    """
    def record(rows: list[dict]) -> dict:
        out = totals(rows)
        out.update(rows=rows, dataset=str(Path(root)), trials=len(rows), trials_requested=len(folders),
                   partial=len(rows) < len(folders),
                   params=params_record(params), workers=workers, machine=machine_record())
        return out

    try:
        rows = run_trials(trial, list(range(len(folders))), workers=workers, on_result=on_result)
    except TrialsInterrupted as exc:
        exc.partial = record(exc.results)
        raise
    return record(rows)


def params_record(params: DetectionParams) -> dict:
    """JSON-ready fields of `params` (tuples as lists), for benchmark records."""
    from dataclasses import asdict

    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(params).items()}
