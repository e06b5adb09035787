"""Render docs/rerun_replay.png: what ``gapflyt replay --rerun`` logs, drawn with matplotlib.

The rerun viewer needs a display and a GPU, so this figure is drawn from the
same data the .rrd holds (read back with rerun's RrdReader would give the
same): one onboard frame with the tracked opening, safe point and body point
(the ``camera/image`` entities), the 3D path with the walls and the gap
(``world/*``), and the commanded velocities (``command/v*``).

    gapflyt fly --seed 0 --record /tmp/flight.mcap --out /tmp/fly
    python docs/make_rerun_figure.py /tmp/flight.mcap docs/rerun_replay.png
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gapflyt.sim.replay import open_recording, replay_recording  # noqa: E402
from gapflyt.sim.scene import Scene  # noqa: E402
from gapflyt.viz.flight import draw_overlay  # noqa: E402
from gapflyt.viz.rerun import WALL_HALF_SIZE_M  # noqa: E402


def main(bag: str, png: str) -> None:
    recording = open_recording(bag)
    kept = []

    def keep(output, record, frame):
        if record is not None and record.safe_point_px is not None and output.phase == "approach":
            kept.append(record)

    result = replay_recording(recording, on_frame=keep)
    scene = Scene.from_dict(recording.document["flight"]["scene"])
    fig = plt.figure(figsize=(15, 4.8))
    ax = fig.add_subplot(1, 3, 1)
    ax.imshow(draw_overlay(kept[len(kept) // 2]))
    ax.set_title("camera/image + contour, safe_point, body_point")
    ax.axis("off")
    ax = fig.add_subplot(1, 3, 2, projection="3d")
    pos = result.positions
    ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color="tab:cyan", label="world/trajectory")
    hu, hv = WALL_HALF_SIZE_M
    for wall, colour in ((scene.foreground, "0.6"), (scene.background, "0.35")):
        c = wall.to_world([[-hu, -hv], [hu, -hv], [hu, hv], [-hu, hv], [-hu, -hv]])
        ax.plot(c[:, 0], c[:, 1], c[:, 2], color=colour)
    gap = np.vstack([scene.gap_polygon_world, scene.gap_polygon_world[:1]])
    ax.plot(gap[:, 0], gap[:, 1], gap[:, 2], color="gold", lw=2, label="world/gap")
    ax.set_xlabel("X_W m")
    ax.set_ylabel("Y_W m")
    ax.set_zlabel("Z_W m")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("world: path, walls, gap")
    ax = fig.add_subplot(1, 3, 3)
    t = np.array([c[0] for c in result.commands])
    v = np.array([c[1][:3] for c in result.commands], dtype=float)
    for k, axis in enumerate("xyz"):
        ax.plot(t, v[:, k], label=f"command/v{axis}")
    ax.set_xlabel("time s")
    ax.set_ylabel("m/s")
    ax.legend(fontsize=8)
    ax.set_title("commanded velocity")
    fig.suptitle("gapflyt replay --rerun: the logged entities (matplotlib rendering; the viewer needs a display)")
    fig.tight_layout()
    fig.savefig(png, dpi=110)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
