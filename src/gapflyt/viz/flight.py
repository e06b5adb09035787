"""Pictures of a flight: the onboard video with overlays and the trajectory in three views (paper Fig. 8)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from gapflyt.constants import CAMERA_FRAME_RATE_HZ
from gapflyt.errors import InvalidInputError
from gapflyt.mission.outcome import FrameRecord
from gapflyt.mission.status import MissionPhase
from gapflyt.sim.harness import MissionResult
from gapflyt.sim.scene import Scene

__all__ = ["draw_overlay", "write_onboard_video", "plot_trajectory"]

#: Colours (RGB) of the overlays.
SAFE_POINT_RGB = (40, 220, 40)
BODY_POINT_RGB = (230, 40, 40)
CONTOUR_RGB = (250, 220, 0)

#: Trajectory colours by phase (the paper: cyan detection, red traversal).
PHASE_COLOURS = {
    MissionPhase.HOVER: "0.5", MissionPhase.SCAN: "c", MissionPhase.ALIGN: "tab:orange", MissionPhase.BACK_OFF: "tab:olive",
    MissionPhase.APPROACH: "r", MissionPhase.TRAVERSE: "darkred", MissionPhase.RECOVER: "m", MissionPhase.HOLD: "k",
}


def draw_overlay(record: FrameRecord) -> np.ndarray:
    """The frame with the tracked opening (yellow), safe point (green), body centre's projection (red) and phase."""
    img = np.ascontiguousarray(record.image.copy())
    if record.contour_px is not None and len(record.contour_px) >= 3:
        cv2.polylines(img, [np.round(record.contour_px).astype(np.int32).reshape(-1, 1, 2)], True, CONTOUR_RGB, 2)
    if record.safe_point_px is not None:
        p = tuple(int(round(v)) for v in record.safe_point_px)
        cv2.drawMarker(img, p, SAFE_POINT_RGB, cv2.MARKER_CROSS, 18, 2)
    if record.body_point_px is not None:
        p = tuple(int(round(v)) for v in record.body_point_px)
        cv2.circle(img, p, 7, BODY_POINT_RGB, 2)
    label = f"t={record.time_s:5.2f}s  {record.phase.value}"
    cv2.putText(img, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def write_onboard_video(result: MissionResult, path, fps: float = CAMERA_FRAME_RATE_HZ) -> Path:
    """Write the recorded onboard frames with overlays as an H.264 MP4 (or any format imageio knows)."""
    import imageio.v3 as iio

    if not result.frames:
        raise InvalidInputError("the result has no recorded frames: fly with record_frames=True")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = np.stack([draw_overlay(r) for r in result.frames])
    if path.suffix.lower() == ".mp4":
        iio.imwrite(path, frames, fps=fps, codec="libx264", plugin="pyav")
    else:
        iio.imwrite(path, frames, fps=fps)
    return path


def plot_trajectory(result: MissionResult, scene: Scene, path) -> Path:
    """Save the trajectory in the X–Y, Y–Z and X–Z planes with the gap drawn (like the paper's Fig. 8)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pos = result.positions
    phases = np.array([p.value for p in result.phases])
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
    views = ((0, 1, "X_W (m)", "Y_W (m)"), (1, 2, "Y_W (m)", "Z_W (m)"), (0, 2, "X_W (m)", "Z_W (m)"))
    gap = scene.gap_polygon_world
    fg_y = scene.foreground.center[1]
    for ax, (i, j, xl, yl) in zip(axes, views):
        for phase, colour in PHASE_COLOURS.items():
            sel = phases == phase.value
            if sel.any():
                # The back-off retraces the approach's path backwards: draw it on top, larger.
                on_top = phase is MissionPhase.BACK_OFF
                ax.plot(pos[sel, i], pos[sel, j], ".", ms=4.0 if on_top else 1.5, color=colour,
                        label=phase.value, zorder=3 if on_top else 2)
        if gap is not None:
            closed = np.vstack([gap, gap[:1]])
            if (i, j) == (0, 2):
                ax.fill(closed[:, 0], closed[:, 2], color="0.85", zorder=0)
                ax.plot(closed[:, 0], closed[:, 2], color="0.4", lw=1)
            else:
                # Seen edge-on: the wall is a line, the gap a grey bar on it.
                along = 0 if i == 0 else 2
                lo, hi = gap[:, along].min(), gap[:, along].max()
                if (i, j) == (0, 1):
                    ax.axhline(fg_y, color="0.3", lw=2)
                    ax.plot([lo, hi], [fg_y, fg_y], color="0.8", lw=5)
                else:
                    ax.axvline(fg_y, color="0.3", lw=2)
                    ax.plot([fg_y, fg_y], [lo, hi], color="0.8", lw=5)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, markerscale=6, loc="best")
    fig.suptitle(f"{scene.shape} gap: {result.status.value} (t = {result.time_s:.2f} s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
