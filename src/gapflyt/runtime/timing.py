"""How well the real-time loop kept time: control period, frame age at use, time spent on frames.

A flight stack on a shared or slow computer is starved of processor time
now and then; these figures say how much (:class:`LoopTiming`, in
:attr:`~gapflyt.runtime.loop.RuntimeResult.timing`):

* the control period: intervals between the loop's ticks (its jitter, the longest gap);
* the frame age at use: from a frame's capture (its pairing time) to the
  moment the mission was handed it;
* the frame work: how long the mission took on each frame, by phase; how
  many frames arrived but were never handed over (newer ones came first);
  how often the servoing mission was told that no frame came (video gaps).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

__all__ = ["LoopTiming"]


def _percentiles_ms(values_s: list[float]) -> dict | None:
    """Median, 95th percentile and maximum of `values_s` (seconds) in milliseconds; None when empty."""
    if not values_s:
        return None
    a = 1000.0 * np.asarray(values_s, dtype=float)
    return {"n": int(a.size), "median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
            "max_ms": float(a.max())}


class LoopTiming:
    """Collects the loop's timing (see the module notes); all times on the monotonic clock, seconds."""

    def __init__(self):
        self._last_tick_s: float | None = None
        self.tick_intervals_s: list[float] = []
        self.frame_ages_s: list[float] = []
        self.frame_work_s: dict[str, list[float]] = defaultdict(list)
        self.frames_skipped = 0
        self.frames_missing = 0

    def tick(self, now_s: float) -> None:
        """Note the start of a control tick."""
        if self._last_tick_s is not None:
            self.tick_intervals_s.append(now_s - self._last_tick_s)
        self._last_tick_s = now_s

    def frame_used(self, age_s: float, work_s: float, phase: str) -> None:
        """A frame handed to the mission `age_s` after its capture, which took `work_s` in `phase`."""
        self.frame_ages_s.append(age_s)
        self.frame_work_s[phase].append(work_s)

    def summary(self) -> dict:
        """JSON-ready figures: control period, frame age, frame work by phase, skipped and dropped frames."""
        return {
            "control_period": _percentiles_ms(self.tick_intervals_s),
            "frame_age": _percentiles_ms(self.frame_ages_s),
            "frame_work": {phase: _percentiles_ms(v) for phase, v in self.frame_work_s.items()},
            "frames_skipped": self.frames_skipped, "frames_missing": self.frames_missing,
        }
