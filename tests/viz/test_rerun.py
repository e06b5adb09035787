"""viz.rerun: offline .rrd recordings, read back with rerun's own reader."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.sim.flight import default_flight_scene
from gapflyt.viz.rerun import ENTITIES, RerunLog

rerun_chunk = pytest.importorskip("rerun.chunk", reason="needs the rerun extra: pip install 'gapflyt[rerun]'")


def _entities(path) -> dict[str, int]:
    """Rows logged per entity path, as rerun's RrdReader reads the file."""
    rows: dict[str, int] = {}
    for chunk in rerun_chunk.RrdReader(path).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


@pytest.mark.slow
def test_log_holds_every_entity_over_time(tmp_path):
    path = tmp_path / "run.rrd"
    rng = np.random.default_rng(0)
    square = np.array([[20.0, 10.0], [40.0, 10.0], [40.0, 30.0], [20.0, 30.0]])
    opening = np.zeros((48, 64), bool)
    opening[10:30, 20:40] = True
    with RerunLog(path, "gapflyt-test") as log:
        log.scene(default_flight_scene().scene)
        log.trajectory([0.0, 0.1, 0.2], [[0, 0, 1], [0, 0.1, 1], [0, 0.2, 1]])
        log.at(0.0, 0)
        log.image(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
        log.detection(rng.random((48, 64)).astype(np.float32), opening, square)
        for i in range(1, 4):
            log.at(i / 30, i)
            log.image(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
            log.track(square + i, square * 1.5, (32.0 + i, 20.0), (30.0 + i, 20.0))
        log.commands([(i / 120, (0.1 * i, 0.2, 0.0, None, None, None, None, None)) for i in range(5)])
    rows = _entities(path)
    for key in ("image", "xi", "opening", "contour", "foreground", "background", "foe", "safe_point",
                "trajectory", "vehicle", "foreground_wall", "background_wall", "gap"):
        assert "/" + ENTITIES[key] in rows, key
    assert rows["/" + ENTITIES["image"]] == 4 and rows["/" + ENTITIES["safe_point"]] == 3
    assert rows["/" + ENTITIES["vehicle"]] == 3 and rows[f"/{ENTITIES['command']}/vx"] == 5
    assert not list(tmp_path.glob(".*partial*"))


def test_a_failed_run_leaves_no_recording(tmp_path):
    path = tmp_path / "run.rrd"
    with pytest.raises(RuntimeError, match="boom"):
        with RerunLog(path) as log:
            log.at(0.0, 0)
            raise RuntimeError("boom")
    assert not path.exists() and not list(tmp_path.iterdir())


def test_infinite_foe_and_empty_corners_are_skipped(tmp_path):
    path = tmp_path / "run.rrd"
    with RerunLog(path) as log:
        log.at(0.0, 0)
        log.track(np.zeros((0, 2)), None, (np.inf, np.nan), None)
    assert not {"/" + ENTITIES[k] for k in ("foreground", "background", "foe", "safe_point")} & set(_entities(path))


def test_bad_path_is_refused():
    with pytest.raises(InvalidInputError, match=r"\.rrd"):
        RerunLog("run.mcap")


@pytest.mark.slow
def test_detect_and_track_log_their_entities(tmp_path):
    from typer.testing import CliRunner

    from gapflyt.cli.app import app

    runner = CliRunner()
    scene = tmp_path / "scene"
    assert runner.invoke(app, ["scene", "--seed", "1", "--out", str(scene)]).exit_code == 0
    result = runner.invoke(app, ["detect", *sorted(str(p) for p in scene.glob("frame_*.png")),
                                 "--rerun", str(tmp_path / "detect.rrd")])
    assert result.exit_code in (0, 3), result.output
    rows = _entities(tmp_path / "detect.rrd")
    assert rows["/" + ENTITIES["image"]] == len(list(scene.glob("frame_*.png"))) and "/" + ENTITIES["xi"] in rows
    if result.exit_code == 0:
        assert {"/" + ENTITIES["opening"], "/" + ENTITIES["contour"]} <= set(rows)
    result = runner.invoke(app, ["track", "--frames", "8", "--no-video", "--out", str(tmp_path / "track"),
                                 "--rerun", str(tmp_path / "track.rrd")])
    assert result.exit_code == 0, result.output
    rows = _entities(tmp_path / "track.rrd")
    assert rows["/" + ENTITIES["image"]] == 8 and rows["/" + ENTITIES["safe_point"]] >= 7
    assert {"/" + ENTITIES[k] for k in ("foreground", "background", "foe", "contour", "opening", "xi")} <= set(rows)
    assert rows["/" + ENTITIES["opening"]] == 1 and rows["/" + ENTITIES["xi"]] == 1  # the reference's
