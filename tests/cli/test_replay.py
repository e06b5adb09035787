"""``gapflyt fly --record`` and ``gapflyt replay``: real bags, replayed through the onboard mission."""

from __future__ import annotations

import csv
import json
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from gapflyt.cli.app import app
from gapflyt.sim.flightlog import COMMAND_COLUMNS
from gapflyt.sim.recording import TOPICS
from gapflyt.sources import Frame, PoseEstimate, bag_info, write_bag
from gapflyt.viz.rerun import ENTITIES

runner = CliRunner()

#: Physics rate of the default MissionConfig: one odometry message per control tick.
PHYSICS_RATE_HZ = 120.0


def _rows(path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def recorded_flight(tmp_path_factory):
    """One simulated flight (seed 2), recorded as a ROS 2 MCAP bag and logged to rerun."""
    base = tmp_path_factory.mktemp("flight")
    bag, rrd, out = base / "flight.mcap", base / "flight.rrd", base / "fly"
    result = runner.invoke(app, ["fly", "--seed", "2", "--out", str(out), "--record", str(bag), "--rerun", str(rrd)])
    assert result.exit_code == 0, result.output
    return {"bag": bag, "rrd": rrd, "fly": out, "base": base}


@pytest.mark.slow
def test_recording_holds_standard_messages_at_the_physics_rate(recorded_flight):
    info = {t.name: t for t in bag_info(recorded_flight["bag"]).topics}
    expected = {TOPICS["image"]: "sensor_msgs/msg/Image", TOPICS["camera_info"]: "sensor_msgs/msg/CameraInfo",
                TOPICS["odometry"]: "nav_msgs/msg/Odometry", TOPICS["imu"]: "sensor_msgs/msg/Imu",
                TOPICS["cmd_vel"]: "geometry_msgs/msg/TwistStamped", TOPICS["detection"]: "sensor_msgs/msg/Image"}
    for topic, msgtype in expected.items():
        assert info[topic].msgtype == msgtype, topic
    commands = _rows(recorded_flight["fly"] / "commands.csv")
    frames = [r for r in _rows(recorded_flight["fly"] / "frames.csv") if r["frame"]]
    # Every tick's estimate is recorded, at the physics rate; one image per frame the mission received.
    assert abs(info[TOPICS["odometry"]].count - len(commands)) <= 1
    assert info[TOPICS["odometry"]].rate_hz == pytest.approx(PHYSICS_RATE_HZ, rel=1e-3)
    assert info[TOPICS["image"]].count == info[TOPICS["camera_info"]].count == len(frames)
    assert info[TOPICS["cmd_vel"]].count == len(commands)
    assert info[TOPICS["detection"]].count == sum(1 for r in frames if r["detection_frame"]) >= 1


@pytest.mark.slow
def test_replay_reproduces_the_flight_exactly(recorded_flight):
    out = recorded_flight["base"] / "replay"
    result = runner.invoke(app, ["replay", str(recorded_flight["bag"]), "--out", str(out)])
    assert result.exit_code == 0, result.output
    for name in ("frames.csv", "commands.csv"):
        flown = (recorded_flight["fly"] / name).read_text()
        replayed = (out / name).read_text()
        assert replayed == flown, name  # floats are written with repr: equal text is equal bits
    rows = _rows(out / "frames.csv")
    assert {"active scan", "align", "approach"} <= {r["phase"] for r in rows}
    assert any(r["safe_x_px"] for r in rows) and any(r["detection_frame"] for r in rows)
    assert (out / "replay.mp4").stat().st_size > 10_000
    summary = json.loads((out / "replay.json").read_text())
    assert summary["simulated_flight"] and summary["frames"] == len(rows) and summary["skipped_frames"] == 0


@pytest.mark.slow
def test_recorded_cmd_vel_is_the_command_sent(recorded_flight):
    from rosbags.highlevel import AnyReader

    sent = []
    with AnyReader([recorded_flight["bag"]]) as reader:
        conns = [c for c in reader.connections if c.topic == TOPICS["cmd_vel"]]
        for conn, _t, raw in reader.messages(connections=conns):
            v = reader.deserialize(raw, conn.msgtype).twist.linear
            sent.append((v.x, v.y, v.z))
    logged = [tuple(float(r[c]) for c in COMMAND_COLUMNS[:3]) for r in _rows(recorded_flight["fly"] / "commands.csv")]
    assert sent == logged


#: What issue 11 asks a mission's ``.rrd`` to hold (fly, and replay of a simulated flight): the frames, Ξ,
#: the opening O and its contour; F/B corners, the FOE and the safe point over time; the 3D trajectory with
#: the walls and the gap; the commanded velocities.
MISSION_ENTITIES = ("image", "xi", "opening", "contour", "foreground", "background", "foe", "safe_point",
                    "body_point", "phase", "trajectory", "vehicle", "foreground_wall", "background_wall", "gap")


def _rrd_rows(path) -> dict[str, int]:
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(path).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


def _check_mission_rrd(path, frames_csv) -> None:
    rows = _rrd_rows(path)
    for key in MISSION_ENTITIES:
        assert "/" + ENTITIES[key] in rows, key
    assert {f"/{ENTITIES['command']}/v{a}" for a in "xyz"} <= set(rows)
    frames = [r for r in _rows(frames_csv) if r["frame"]]
    tracked = sum(1 for r in frames if r["safe_x_px"])
    assert rows["/" + ENTITIES["image"]] == len(frames)
    assert rows["/" + ENTITIES["opening"]] == sum(1 for r in frames if r["detection_frame"]) >= 1
    # The tracker steps on every tracked frame (and on a few it loses): corners at least there.
    assert rows["/" + ENTITIES["foreground"]] >= tracked > 0


@pytest.mark.slow
def test_fly_rerun_recording_holds_the_flight_entities(recorded_flight):
    _check_mission_rrd(recorded_flight["rrd"], recorded_flight["fly"] / "frames.csv")


@pytest.mark.slow
def test_replay_rerun_recording_holds_the_flight_entities(recorded_flight):
    out, rrd = recorded_flight["base"] / "replay-rerun", recorded_flight["base"] / "replay.rrd"
    result = runner.invoke(app, ["replay", str(recorded_flight["bag"]), "--out", str(out), "--no-video",
                                 "--rerun", str(rrd)])
    assert result.exit_code == 0, result.output
    _check_mission_rrd(rrd, out / "frames.csv")


@pytest.mark.slow
def test_tracker_points_map_back_to_the_frame(recorded_flight):
    """The stabilised-camera points that the rerun log maps to frame pixels land where the overlay's safe point is."""
    from gapflyt.sim.replay import open_recording, replay_recording
    from gapflyt.viz.rerun import stabilised_to_frame

    errors = []

    def on_frame(mission, output, frame, estimate):
        # The overlay's aim point in the stabilised camera (since the aim became the median of the last few
        # measured wall points, it is no longer the tracker's own filtered safe point).
        overlay = mission._overlay
        if output.safe_point_px is None or overlay is None:
            return
        stable = np.asarray(overlay.safe_point_px)
        errors.append(np.linalg.norm(stabilised_to_frame(mission, estimate, [stable])[0] - output.safe_point_px))

    replay_recording(open_recording(recorded_flight["bag"]), on_frame=on_frame)
    assert len(errors) > 10 and max(errors) < 1e-6


@pytest.mark.slow
def test_attitude_control_records_the_attitude_and_thrust_commanded(tmp_path):
    """cmd_ctatt sends no velocity: its recording holds the attitude and thrust sent, and replays exactly."""
    from gapflyt.mission.config import MissionConfig
    from gapflyt.sim.flight import default_flight_scene
    from gapflyt.sim.flightlog import command_csv, frame_csv
    from gapflyt.sim.harness import fly_mission
    from gapflyt.sim.replay import open_recording, replay_recording
    from gapflyt.sources.bagread import open_bag

    bag = tmp_path / "attitude.mcap"
    config = MissionConfig(control_abstraction="cmd_ctatt")
    flown = fly_mission(default_flight_scene(), config, seed=1, record=bag)
    sent = {"cmd_attitude": [], "cmd_thrust": []}
    with open_bag(bag) as reader:
        topics = {TOPICS[k]: k for k in sent}
        assert TOPICS["cmd_vel"] not in reader.topics
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn)
            if conn.msgtype == "geometry_msgs/msg/QuaternionStamped":
                q = msg.quaternion
                sent["cmd_attitude"].append((q.x, q.y, q.z, q.w))
            else:
                assert conn.msgtype == "geometry_msgs/msg/WrenchStamped" and msg.header.frame_id == "base_link"
                sent["cmd_thrust"].append(msg.wrench.force.z)
    commanded = [values for _t, values in flown.commands]
    assert sent["cmd_thrust"] == [v[3] for v in commanded] and len(commanded) > 100
    assert sent["cmd_attitude"] == [tuple(v[4:8]) for v in commanded]
    replayed = replay_recording(open_recording(bag))
    assert command_csv(replayed.commands) == command_csv(flown.commands)
    assert frame_csv(replayed.outputs) == frame_csv(flown.frame_outputs)
    # In rerun, the commanded thrust and attitude are time series, one row per tick.
    from gapflyt.viz.rerun import RerunLog

    with RerunLog(tmp_path / "commands.rrd") as log:
        log.commands(flown.commands)
    rows = _rrd_rows(tmp_path / "commands.rrd")
    assert all(rows[f"/{ENTITIES['command']}/{name}"] == len(commanded) for name in ("thrust", "roll", "pitch"))


@pytest.mark.slow
def test_ros1_recording_replays_exactly(tmp_path):
    bag, fly_out, replay_out = tmp_path / "flight.bag", tmp_path / "fly", tmp_path / "replay"
    result = runner.invoke(app, ["fly", "--seed", "5", "--out", str(fly_out), "--record", str(bag)])
    assert result.exit_code in (0, 1), result.output
    result = runner.invoke(app, ["replay", str(bag), "--out", str(replay_out), "--no-video"])
    assert result.exit_code == 0, result.output
    assert (replay_out / "frames.csv").read_text() == (fly_out / "frames.csv").read_text()
    assert (replay_out / "commands.csv").read_text() == (fly_out / "commands.csv").read_text()
    assert not (replay_out / "replay.mp4").exists()


@pytest.mark.slow
def test_replay_selection_starts_at_the_first_selected_frame(recorded_flight):
    out = recorded_flight["base"] / "replay-selected"
    result = runner.invoke(app, ["replay", str(recorded_flight["bag"]), "--out", str(out), "--start", "5",
                                 "--frames", "10", "--no-video"])
    assert result.exit_code == 0, result.output
    rows = _rows(out / "frames.csv")
    delivered = [int(r["frame"]) for r in rows if r["frame"]]
    # The mission takes frames while it hovers, not while the scan settles: the rest count as skipped.
    assert delivered[0] == 5 and set(delivered) <= set(range(5, 15))
    assert len(delivered) + json.loads((out / "replay.json").read_text())["skipped_frames"] == 10
    assert float(rows[0]["time_s"]) == 0.0  # the mission's clock starts at the first replayed tick


def _small_bag(path, *, odometry: bool = True, frames: int = 12):
    """A bag as a real camera and autopilot leave it: images with odometry, no gapflyt settings."""
    rng = np.random.default_rng(0)
    recorded = []
    for i in range(frames):
        t = i / 30.0
        pose = PoseEstimate(time_s=t, offset_s=0.0, rotation=np.eye(3), position=[0.0, 0.1 * t, 1.0],
                            velocity=[0.0, 0.1, 0.0], body_rates=[0.0, 0.0, 0.0]) if odometry else None
        recorded.append(Frame(index=i, time_s=t, image=rng.integers(0, 255, (48, 64, 3), dtype=np.uint8),
                              odometry=pose))
    return write_bag(path, recorded)


@pytest.mark.slow
def test_replay_of_a_bag_without_gapflyt_settings_uses_the_defaults(tmp_path):
    bag = _small_bag(tmp_path / "camera.mcap")
    out = tmp_path / "replay"
    result = runner.invoke(app, ["replay", str(bag), "--out", str(out), "--no-video"])
    assert result.exit_code == 0, result.output
    assert "mission config: the defaults" in result.output and "ideal pinhole" in result.output
    rows = _rows(out / "frames.csv")
    assert rows and rows[0]["phase"] == "hover" and rows[0]["cmd_vx_mps"] == "0.0"
    assert not json.loads((out / "replay.json").read_text())["simulated_flight"]


@pytest.mark.slow
def test_replay_refuses_a_bag_without_odometry(tmp_path):
    bag = _small_bag(tmp_path / "images.bag", odometry=False)
    result = runner.invoke(app, ["replay", str(bag), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "no odometry" in result.output and "Traceback" not in result.output


@pytest.mark.slow
def test_replay_refuses_a_missing_bag_and_a_bad_selection(tmp_path):
    result = runner.invoke(app, ["replay", str(tmp_path / "nothing.mcap"), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "not found" in result.output
    bag = _small_bag(tmp_path / "camera.mcap")
    result = runner.invoke(app, ["replay", str(bag), "--out", str(tmp_path / "out"), "--start", "99"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert not (tmp_path / "out" / "frames.csv").exists()


@pytest.mark.slow
def test_fly_record_refuses_bad_paths_before_flying(tmp_path):
    result = runner.invoke(app, ["fly", "--out", str(tmp_path / "out"), "--record", str(tmp_path / "flight.txt")])
    assert result.exit_code == 2 and ".bag, .mcap, .db3" in result.output
    existing = tmp_path / "old.bag"
    existing.write_bytes(b"keep")
    result = runner.invoke(app, ["fly", "--out", str(tmp_path / "out"), "--record", str(existing)])
    assert result.exit_code == 2 and "exists already" in result.output
    assert existing.read_bytes() == b"keep"


@pytest.mark.slow
def test_rerun_without_the_sdk_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # what an environment without rerun-sdk imports
    bag = _small_bag(tmp_path / "camera.mcap")
    result = runner.invoke(app, ["replay", str(bag), "--out", str(tmp_path / "out"),
                                 "--rerun", str(tmp_path / "r.rrd")])
    assert result.exit_code == 2 and "gapflyt[rerun]" in result.output
    result = runner.invoke(app, ["fly", "--out", str(tmp_path / "fly"), "--rerun", str(tmp_path / "f.rrd")])
    assert result.exit_code == 2 and "gapflyt[rerun]" in result.output
