"""``gapflyt detect``, ``track`` and ``bag info`` on real files: folders, globs, videos, ROS 1 and ROS 2 bags.

The recordings are rendered scans of a known scene written with the project's
own writers (PyAV videos, rosbags bags with odometry and IMU from the rendered
poses), so detections and metric sizes are checked against the scene.
"""

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from gapflyt import sim
from gapflyt.cli import EXIT_BAD_INPUT, EXIT_NO_GAP, app
from gapflyt.geometry.camera import Pose, rotation_about_axis
from gapflyt.sim.scan import reference_index, scan_camera, scan_poses
from gapflyt.sources import BagWriter, Frame, PoseEstimate, write_bag
from gapflyt.sources.bench import synthetic_frames
from gapflyt.sources.video import write_video
from gapflyt.vehicle.camera_mount import DEFAULT_CAMERA_UPTILT_DEG, CameraMount, camera_rotation

runner = CliRunner()
WIDTH, HEIGHT = 384, 256
N_SCAN = 4
REF = reference_index(N_SCAN)
FPS = 30.0
#: Metric size against the scene's gap: within 10 % (the opening's extent is
#: detected to a few pixels of ~120 px; the depth from the wall's flow to ~2 %).
SIZE_TOLERANCE = 0.10
#: Wall depth against the scene's: within 5 %.
DEPTH_TOLERANCE = 0.05
#: Opening against the rendered gap of the reference: IoU at least this.
MIN_IOU = 0.75


def _invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def _body_poses(camera_poses, camera):
    """Body poses (ROS base_link) whose camera, mounted like the CLI assumes, has `camera_poses`."""
    mount = CameraMount(camera=camera, rotation_body_camera=camera_rotation(DEFAULT_CAMERA_UPTILT_DEG))
    out = []
    for pose in camera_poses:
        rotation = pose.rotation @ mount.rotation_body_camera.T
        out.append((pose.position - rotation @ mount.position_body_m, rotation))
    return out


def _recorded(rendered, with_attitude=True, time_offset_s=0.0):
    """Frames with the odometry (and IMU attitude) of the rendered poses, at FPS."""
    frames = []
    for i, ((position, rotation), r) in enumerate(zip(_body_poses([f.pose for f in rendered], rendered[0].camera),
                                                      rendered)):
        t = i / FPS
        odo = PoseEstimate(time_s=t + time_offset_s, offset_s=time_offset_s, rotation=rotation, position=position)
        att = PoseEstimate(time_s=t, offset_s=0.0, rotation=rotation) if with_attitude else None
        frames.append(Frame(index=i, time_s=t, image=r.image, odometry=odo, attitude=att))
    return frames


def _iou(mask_path, truth) -> float:
    o = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED) > 0
    return float((o & truth).sum() / (o | truth).sum())


@pytest.fixture(scope="module")
def scene():
    return sim.make_scene()


@pytest.fixture(scope="module")
def rendered(scene):
    """The diagonal scan of the default scene at 384x256: N_SCAN + 1 frames, reference REF."""
    frames, ref = sim.simulate_scan(scene, n_frames=N_SCAN, width=WIDTH, height=HEIGHT)
    assert ref == REF
    return frames


@pytest.fixture(scope="module")
def rotated(scene):
    """The same scan with the attitude wobbling by 1-1.5 degrees between stops (yaw and pitch)."""
    camera = scan_camera(WIDTH, HEIGHT)
    yaw, pitch = [1.5, -1.0, 0.0, 1.2, -1.5], [-1.0, 1.2, 0.0, -1.5, 1.0]
    poses = [Pose(p.position, rotation_about_axis((0, 0, 1), y) @ rotation_about_axis((1, 0, 0), x) @ p.rotation)
             for p, y, x in zip(scan_poses(Pose.looking_forward(), n_frames=N_SCAN), yaw, pitch)]
    return sim.render_scan(scene, camera, poses)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory, rendered):
    """The scan as PNG files, a padded video, a ROS 1 bag and a ROS 2 mcap (odometry + IMU)."""
    root = tmp_path_factory.mktemp("recordings")
    folder = root / "frames"
    folder.mkdir()
    for i, f in enumerate(rendered):
        cv2.imwrite(str(folder / f"frame_{i * 5}.png"), f.image[..., ::-1])  # natural order: 0, 5, 10, 15, 20
    # The video holds other frames around the scan: only --start 3 --step 2 --frames 5 picks the scan.
    filler = synthetic_frames(12, WIDTH, HEIGHT, seed=7)
    video = [filler.pop() for _ in range(3)]
    for f in rendered:
        video += [f.image, filler.pop()]
    write_video(root / "scan.mp4", video, FPS, bit_rate=4_000_000)
    frames = _recorded(rendered)
    return {"folder": folder, "video": root / "scan.mp4", "ros1": write_bag(root / "scan.bag", frames),
            "ros2": write_bag(root / "scan.mcap", frames)}


def _size_against_scene(report, scene):
    minx, miny, maxx, maxy = scene.gap_polygon.bounds
    metric = report["metric"]
    assert metric["available"], metric
    assert metric["width_m"] == pytest.approx(maxx - minx, rel=SIZE_TOLERANCE)
    assert metric["height_m"] == pytest.approx(maxy - miny, rel=SIZE_TOLERANCE)
    assert metric["depth_m"] == pytest.approx(scene.foreground.center[1], rel=DEPTH_TOLERANCE)


@pytest.mark.slow
def test_detect_on_a_folder_and_a_glob(recordings, rendered, tmp_path):
    truth = rendered[0].gap_mask
    for spec in (recordings["folder"], recordings["folder"] / "frame_*.png"):
        result = _invoke("detect", spec, "--out-json", tmp_path / "r.json", "--out-mask", tmp_path / "o.png")
        assert result.exit_code == 0, result.output
        report = json.loads((tmp_path / "r.json").read_text())
        assert report["reference"] == "frame_0.png" and report["frames"][-1] == "frame_20.png"
        assert report["source_kind"] == "images" and _iou(tmp_path / "o.png", truth) >= MIN_IOU
        assert "ideal pinhole" in result.output and report["camera"]["assumed_pinhole_hfov_deg"] == 70.0
        assert not report["metric"]["available"] and "no recorded odometry" in report["metric"]["reason"]
        assert "no metric size" in result.output


@pytest.mark.slow
def test_detect_on_a_video_with_a_selection(recordings, rendered, tmp_path):
    result = _invoke("detect", recordings["video"], "--start", 3, "--step", 2, "--frames", 5, "--ref-index", REF,
                     "--out-json", tmp_path / "r.json", "--out-mask", tmp_path / "o.png")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["frame_indices"] == [7, 3, 5, 9, 11]  # the reference first, then the scan frames
    assert report["frame_times_s"][0] == pytest.approx(7 / FPS, abs=1e-6)
    assert _iou(tmp_path / "o.png", rendered[REF].gap_mask) >= MIN_IOU
    by_time = _invoke("detect", recordings["video"], "--start-time", 3 / FPS, "--step", 2, "--frames", 5,
                      "--out-json", tmp_path / "t.json")
    assert by_time.exit_code == 0, by_time.output
    assert json.loads((tmp_path / "t.json").read_text())["frame_indices"] == [3, 5, 7, 9, 11]


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ros1", "ros2"])
def test_detect_in_a_bag_measures_the_gap(recordings, rendered, scene, tmp_path, kind):
    result = _invoke("detect", recordings[kind], "--ref-index", REF, "--out-json", tmp_path / "r.json",
                     "--out-mask", tmp_path / "o.png")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["source_kind"] == kind and report["derotated"]
    _size_against_scene(report, scene)
    assert report["metric"]["fits"] and report["metric"]["vehicle"] == "Bebop 2"
    assert "gap size:" in result.output and "m wide" in result.output and "fits" in result.output
    assert _iou(tmp_path / "o.png", rendered[REF].gap_mask) >= MIN_IOU
    small = _invoke("detect", recordings[kind], "--ref-index", REF, "--vehicle-size", "1.2x0.3")
    assert small.exit_code == 0 and "does not fit" in small.output, small.output


@pytest.mark.slow
def test_detect_in_a_bag_logs_the_scan_and_its_path_to_rerun(recordings, tmp_path):
    """The .rrd of a detection in a bag with odometry: frames, Ξ, O, its contour and the recorded path."""
    rerun_chunk = pytest.importorskip("rerun.chunk")
    from gapflyt.viz.rerun import ENTITIES

    result = _invoke("detect", recordings["ros2"], "--ref-index", REF, "--rerun", tmp_path / "d.rrd")
    assert result.exit_code == 0, result.output
    rows: dict[str, int] = {}
    for chunk in rerun_chunk.RrdReader(tmp_path / "d.rrd").stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    for key in ("image", "xi", "opening", "contour", "trajectory"):
        assert "/" + ENTITIES[key] in rows, key
    assert rows["/" + ENTITIES["image"]] == rows["/" + ENTITIES["vehicle"]] == N_SCAN + 1


@pytest.mark.slow
def test_the_recorded_attitude_derotates_the_scan(rotated, scene, tmp_path):
    bag = write_bag(tmp_path / "rot.mcap", _recorded(rotated))
    result = _invoke("detect", bag, "--ref-index", REF, "--out-mask", tmp_path / "o.png",
                     "--out-json", tmp_path / "r.json")
    assert result.exit_code == 0, result.output
    assert _iou(tmp_path / "o.png", rotated[REF].gap_mask) >= MIN_IOU
    _size_against_scene(json.loads((tmp_path / "r.json").read_text()), scene)
    # The same images without attitude: the rotation's flow swamps the parallax.
    for i, f in enumerate(rotated):
        cv2.imwrite(str(tmp_path / f"r{i}.png"), f.image[..., ::-1])
    plain = _invoke("detect", *[tmp_path / f"r{i}.png" for i in range(len(rotated))], "--ref-index", REF,
                    "--out-mask", tmp_path / "p.png")
    assert plain.exit_code == EXIT_NO_GAP or _iou(tmp_path / "p.png", rotated[REF].gap_mask) < 0.5


def _ros_yaml(path, camera, width, height):
    k = [camera.fx, 0.0, camera.cx, 0.0, camera.fy, camera.cy, 0.0, 0.0, 1.0]
    path.write_text(
        f"image_width: {width}\nimage_height: {height}\ncamera_name: front\n"
        f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: {k}\n"
        "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n")
    return path


def _opencv_yaml(path, camera, width, height):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", width)
    fs.write("image_height", height)
    fs.write("camera_matrix", np.array(camera.K))
    fs.write("distortion_coefficients", np.zeros((1, 5)))
    fs.release()
    return path


@pytest.mark.slow
@pytest.mark.parametrize("writer", [_ros_yaml, _opencv_yaml])
def test_camera_calibration_in_both_formats(recordings, rendered, scene, tmp_path, writer):
    camera = rendered[0].camera
    yaml = writer(tmp_path / "camera.yaml", camera, WIDTH, HEIGHT)
    result = _invoke("detect", recordings["ros2"], "--ref-index", REF, "--camera", yaml,
                     "--out-json", tmp_path / "r.json")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["camera"]["calibrated"] and report["camera"]["fx"] == pytest.approx(camera.fx)
    assert "ideal pinhole" not in result.output
    _size_against_scene(report, scene)
    # A calibration of another size is refused before any output.
    other = writer(tmp_path / "other.yaml", camera, 640, 480)
    bad = _invoke("detect", recordings["ros2"], "--camera", other, "--out-json", tmp_path / "bad.json")
    assert bad.exit_code == EXIT_BAD_INPUT and "640x480" in bad.output and "384x256" in bad.output
    assert not (tmp_path / "bad.json").exists()


@pytest.mark.slow
def test_track_in_a_recording(scene, tmp_path):
    camera = scan_camera(WIDTH, HEIGHT)
    poses = list(scan_poses(Pose.looking_forward(), n_frames=N_SCAN))
    last = poses[-1]
    poses += [Pose(last.position + [0.0, 0.06 * k, 0.0], last.rotation) for k in range(1, 11)]
    frames = sim.render_scan(scene, camera, poses)
    bag = write_bag(tmp_path / "approach.mcap", _recorded(frames), compressed="jpeg")
    result = _invoke("track", bag, "--out", tmp_path / "out")
    assert result.exit_code == 0, result.output
    rows = (tmp_path / "out" / "track.csv").read_text().splitlines()
    assert len(rows) == 1 + len(frames) and rows[0].startswith("frame,time_s,x_s,y_s")
    x, y = (float(v) for v in rows[-1].split(",")[2:4])
    ys, xs = np.nonzero(frames[-1].gap_mask)
    # The safe point stays inside the growing gap, within 5 % of the diagonal of its centre.
    assert np.hypot(x - xs.mean(), y - ys.mean()) <= 0.05 * np.hypot(WIDTH, HEIGHT)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["frames_tracked"] == len(frames) - 1 and summary["derotated"]
    assert (tmp_path / "out" / "track.mp4").stat().st_size > 0
    assert not list((tmp_path / "out").glob(".track.partial*"))


# Bad input: exit 2, a message naming the problem, nothing written.

@pytest.fixture(scope="module")
def small(tmp_path_factory):
    root = tmp_path_factory.mktemp("small")
    textures = synthetic_frames(6, 64, 48, seed=2)
    frames = [Frame(index=i, time_s=0.1 * i, image=img,
                    odometry=PoseEstimate(time_s=0.1 * i, offset_s=0.0, rotation=np.eye(3), position=[0, 0.02 * i, 0]))
              for i, img in enumerate(textures)]
    return {"textures": textures, "bag": write_bag(root / "small.bag", frames), "root": root}


def _bad(args, message, tmp_path):
    outputs = ["--out-json", tmp_path / "r.json", "--out-mask", tmp_path / "o.png"]
    result = _invoke("detect", *args, *outputs)
    assert result.exit_code == EXIT_BAD_INPUT, (args, result.output)
    assert message in result.output, (message, result.output)
    assert "Traceback" not in result.output
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "o.png").exists()


def test_bag_without_image_topic(tmp_path):
    with BagWriter(tmp_path / "odo.mcap") as bag:
        bag.write_odometry("/odom", 0.0, [0, 0, 0], np.eye(3))
    _bad([tmp_path / "odo.mcap"], "no image topic", tmp_path)


def test_unknown_encoding(tmp_path):
    with BagWriter(tmp_path / "yuv.bag") as bag:
        T = bag._types()
        msg = T["sensor_msgs/msg/Image"](
            header=bag._header(bag._stamp(0.0), "camera"), height=48, width=64, encoding="yuv422",
            is_bigendian=0, step=128, data=np.zeros(48 * 128, np.uint8))
        bag._write("/cam/image", "sensor_msgs/msg/Image", bag._stamp(0.0), msg)
    _bad([tmp_path / "yuv.bag"], "encoding 'yuv422'", tmp_path)


def test_odometry_not_overlapping(small, tmp_path):
    with BagWriter(tmp_path / "late.bag") as bag:
        for i in range(3):
            bag.write_image("/cam/image", 0.1 * i, small["textures"][i])
            bag.write_odometry("/odom", 50.0 + 0.1 * i, [0, 0, 0], np.eye(3))
    _bad([tmp_path / "late.bag"], "do not overlap the images in time", tmp_path)


def test_corrupt_video_and_start_past_the_end(small, tmp_path):
    (tmp_path / "broken.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42 but nothing else")
    _bad([tmp_path / "broken.mp4"], "broken.mp4", tmp_path)
    video = write_video(tmp_path / "v.mp4", small["textures"], 10.0)
    _bad([video, "--start", 6], "past the end", tmp_path)
    _bad([small["bag"], "--start", 10], "past the end", tmp_path)
    _bad([small["bag"], "--start", 1, "--start-time", 0.1], "not both", tmp_path)


def test_selection_and_reference_errors(small, tmp_path):
    _bad([small["bag"], "--frames", 1], "fewer than two images", tmp_path)
    _bad([small["bag"], "--ref-index", 5], "reference index 5", tmp_path)
    _bad([small["bag"], "--vehicle-size", "wide"], "--vehicle-size", tmp_path)
    _bad([small["bag"], "--hfov", 200], "hfov", tmp_path)
    _bad([small["root"] / "*.nothing"], "matches no file", tmp_path)
    _bad([], "no SOURCE", tmp_path)
    many = tmp_path / "many"
    many.mkdir()
    for i in range(40):
        cv2.imwrite(str(many / f"{i}.png"), small["textures"][i % 6])
    _bad([many], "more than 33 frames selected", tmp_path)
    result = _invoke("track", small["bag"], "--scan-frames", 2, "--ref-index", 3, "--out", tmp_path / "t")
    assert result.exit_code == EXIT_BAD_INPUT and "--ref-index" in result.output
    assert not (tmp_path / "t").exists()


def test_bag_info_lists_topics_types_counts_and_rates(small, tmp_path):
    result = _invoke("bag", "info", small["bag"], "--json", tmp_path / "info.json")
    assert result.exit_code == 0, result.output
    for text in ("/camera/image_raw", "sensor_msgs/msg/Image", "/odom", "nav_msgs/msg/Odometry", "10.00"):
        assert text in result.output
    topics = {t["topic"]: t for t in json.loads((tmp_path / "info.json").read_text())["topics"]}
    assert topics["/camera/image_raw"]["count"] == 6 and topics["/odom"]["rate_hz"] == pytest.approx(10.0)
    missing = _invoke("bag", "info", tmp_path / "nope.mcap")
    assert missing.exit_code == EXIT_BAD_INPUT and "nope.mcap" in missing.output
