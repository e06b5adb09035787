"""Cost of reading frames: decoding plus selection per frame, for a video and for bags.

It is compared with the detection time per frame (issue 11 asks for at most
15 %); the CLI's ``bench`` prints it, the numbers belong in BENCHMARKS.md.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from gapflyt._shared.validation import check_integer
from gapflyt.sources.bagread import plan_bag_frames, read_bag_frames, scan_bag
from gapflyt.sources.bagwrite import write_bag
from gapflyt.sources.frame import Frame, PoseEstimate
from gapflyt.sources.selection import FrameSelection
from gapflyt.sources.source import open_source
from gapflyt.sources.video import default_video_codec, write_video

__all__ = ["synthetic_frames", "bench_reading"]


def synthetic_frames(count: int, width: int = 640, height: int = 480, seed: int = 0) -> list[np.ndarray]:
    """`count` RGB uint8 images of a smooth random texture panning 2 px per frame.

    Smooth, so a video codec keeps them at a realistic bit rate, and moving,
    so inter-frame coding does real work.
    """
    rng = np.random.default_rng(seed)
    coarse = rng.random((height // 8 + 2, (width + 2 * count) // 8 + 2, 3)).astype(np.float32)
    texture = cv2.resize(coarse, (coarse.shape[1] * 8, coarse.shape[0] * 8), interpolation=cv2.INTER_CUBIC)
    texture = np.clip(texture * 255.0, 0, 255).astype(np.uint8)
    return [np.ascontiguousarray(texture[:height, 2 * i: 2 * i + width]) for i in range(count)]


def _per_frame_ms(source, repeats: int) -> dict:
    """Best times of `repeats` readings: per frame with the opening, the opening alone, per frame after it, ms.

    Wall-clock times, and the process's CPU time per frame with the opening
    (``cpu_ms_per_frame``), which the load of a shared machine changes less.
    """
    best = best_open = best_after = best_cpu = float("inf")
    count = 0
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        opened = source.open()
        t1 = time.perf_counter()
        count = sum(1 for _frame in opened)
        t2, c2 = time.perf_counter(), time.process_time()
        frames = max(count, 1)
        best = min(best, (t2 - t0) / frames)
        best_open, best_after = min(best_open, t1 - t0), min(best_after, (t2 - t1) / frames)
        best_cpu = min(best_cpu, (c2 - c0) / frames)
    return {"frames_read": count, "ms_per_frame": best * 1e3, "open_ms": best_open * 1e3,
            "ms_per_frame_after_open": best_after * 1e3, "cpu_ms_per_frame": best_cpu * 1e3}


def bench_reading(frames: int = 60, width: int = 640, height: int = 480, step: int = 2,
                  repeats: int = 3, workdir=None) -> list[dict]:
    """Time reading a video and bags of `frames` synthetic frames, with a selection.

    Each recording is read with ``FrameSelection(start=frames // 4, step=step)``
    (so skipping and stopping are part of the cost), `repeats` times; the best
    time is reported per yielded frame, opening (probe, bag scan) included.
    The raw bags are also read as a recording longer than the first pass
    keeps would be (``"..., two passes"``): the scan keeps no image, and the
    selected ones are read again.

    Returns
    -------
    list of dict
        One row per recording: ``{"source", "frames_read", "ms_per_frame",
        "open_ms", "ms_per_frame_after_open", "cpu_ms_per_frame", "megabytes"}``:
        the time per yielded frame with the opening, the opening alone (probe,
        bag scan), the time per frame after it (decoding and selection), and
        the CPU time per frame with the opening.
    """
    frames = check_integer(frames, "frames", 4)
    images = synthetic_frames(frames, width, height)
    selection = FrameSelection(start=frames // 4, step=check_integer(step, "step", 1))
    identity = np.eye(3)
    records = [
        Frame(index=i, time_s=i / 30.0, image=img,
              odometry=PoseEstimate(time_s=i / 30.0, offset_s=0.0, rotation=identity,
                                    position=[0.0, 0.1 * i, 1.0], velocity=[0.0, 3.0, 0.0]))
        for i, img in enumerate(images)
    ]
    rows = []
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        codec = default_video_codec()
        recordings = {
            f"video {width}x{height} {codec}": write_video(Path(tmp) / "clip.mp4", images, 30.0),
            "ROS 2 mcap, raw rgb8": write_bag(Path(tmp) / "raw.mcap", records),
            "ROS 2 mcap, jpeg": write_bag(Path(tmp) / "jpeg.mcap", records, compressed="jpeg"),
            "ROS 1 bag, raw rgb8": write_bag(Path(tmp) / "raw.bag", records),
        }
        readers = {name: _Reopen(path, selection) for name, path in recordings.items()}
        # A recording longer than the first pass keeps (SCAN_KEEP_BYTES) is read in two passes.
        for name in ("ROS 2 mcap, raw rgb8", "ROS 1 bag, raw rgb8"):
            readers[f"{name}, two passes"] = _TwoPasses(recordings[name], selection)
        for name, reader in readers.items():
            path = reader.path
            size = sum(p.stat().st_size for p in ([path] if path.is_file() else path.iterdir()))
            rows.append({"source": name, **_per_frame_ms(reader, repeats), "megabytes": size / 1e6})
    return rows


class _Reopen:
    """Opens the source anew each time, so the bag scan and video probe are timed too."""

    def __init__(self, path, selection):
        self.path, self.selection = path, selection

    def open(self):
        return open_source(self.path, selection=self.selection)


class _TwoPasses(_Reopen):
    """A bag read as one longer than the first pass keeps: the selected images are read in a second pass."""

    def open(self):
        scan = scan_bag(self.path, keep_bytes=0)
        indices = plan_bag_frames(scan, self.selection)
        return read_bag_frames(scan, indices)
