"""The gapflyt command line: outputs, exit codes and messages."""

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from gapflyt import sim
from gapflyt.cli import EXIT_BAD_INPUT, EXIT_NO_GAP, app

runner = CliRunner()


def _invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("scene")
    result = _invoke("scene", "--seed", 4, "--out", out)
    assert result.exit_code == 0, result.output
    return out


def _frames(scene_dir):
    meta = json.loads((scene_dir / "scene.json").read_text())
    files = sorted(scene_dir.glob("frame_*.png"))
    ref = files[meta["reference_index"]]
    return ref, [f for f in files if f != ref]


def test_scene_writes_frames_mask_and_json(scene_dir):
    meta = json.loads((scene_dir / "scene.json").read_text())
    for key in ("shape", "poses", "camera"):
        assert key in json.dumps(meta)
    assert len(list(scene_dir.glob("frame_*.png"))) == 5
    gt = cv2.imread(str(scene_dir / "gt_mask.png"), cv2.IMREAD_UNCHANGED)
    assert gt.shape == (384, 576) and set(np.unique(gt)) <= {0, 255} and gt.max() == 255


def test_detect_writes_mask_json_and_xi(scene_dir, tmp_path):
    ref, others = _frames(scene_dir)
    result = _invoke("detect", ref, *others, "--out-mask", tmp_path / "o.png", "--out-json", tmp_path / "r.json",
                     "--out-xi", tmp_path / "xi.png", "--out-overlay", tmp_path / "ov.png")
    assert result.exit_code == 0, result.output
    assert "gap found" in result.output
    mask = cv2.imread(str(tmp_path / "o.png"), cv2.IMREAD_UNCHANGED)
    gt = cv2.imread(str(scene_dir / "gt_mask.png"), cv2.IMREAD_UNCHANGED) > 0
    assert mask.shape == gt.shape and mask.dtype == np.uint8
    o = mask == 255
    assert (o & gt).sum() / gt.sum() >= 0.75
    report = json.loads((tmp_path / "r.json").read_text())
    for key in ("contour_xy", "centroid_xy", "median_xy", "timings_ms", "params", "confidence"):
        assert key in report
    xi = cv2.imread(str(tmp_path / "xi.png"))
    assert xi.shape == (384, 576, 3)
    assert (tmp_path / "ov.png").exists()


@pytest.mark.slow
def test_detect_no_gap_exits_3(scan_frames, tmp_path):
    scene = sim.Scene(
        foreground=sim.Wall.facing_camera(2.6, sim.load_texture("newsprint", rng=np.random.default_rng(1))),
        background=sim.Wall.facing_camera(5.7, sim.load_texture("brick")),
    )
    ref, others = scan_frames(scene)
    paths = []
    for i, img in enumerate([ref.image, *others]):
        p = tmp_path / f"f{i}.png"
        cv2.imwrite(str(p), img[..., ::-1])
        paths.append(p)
    result = _invoke("detect", *paths)
    assert result.exit_code == EXIT_NO_GAP
    assert "no gap found" in result.output


def test_detect_bad_inputs_exit_2(scene_dir, tmp_path):
    ref, others = _frames(scene_dir)
    cases = []
    cases.append(((ref,), "fewer than two images"))
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.imread(str(others[0]))[:200, :300])
    cases.append(((ref, small), "frame sizes differ"))
    garbage = tmp_path / "garbage.png"
    garbage.write_bytes(b"definitely not a PNG")
    cases.append(((ref, garbage), "cannot read"))
    cases.append(((ref, tmp_path / "missing.png"), "not found"))
    cases.append(((ref, ref), "no motion"))
    flat = tmp_path / "flat.png"
    cv2.imwrite(str(flat), np.full((384, 576), 128, np.uint8))
    cases.append(((flat, flat), "no texture"))
    for args, message in cases:
        result = _invoke("detect", *args)
        assert result.exit_code == EXIT_BAD_INPUT, (args, result.output)
        assert message in result.output, (message, result.output)
    result = _invoke("detect", ref, others[0], "--flow", "flownet9")
    assert result.exit_code == EXIT_BAD_INPUT and "dis-medium" in result.output
    result = _invoke("detect", ref, others[0], "--refine", "magic")
    assert result.exit_code == EXIT_BAD_INPUT and "layers" in result.output


def test_detect_on_real_bebop_frames(shared_data, tmp_path):
    folder = shared_data("data", "gapflyt-real", "scene-b")
    files = sorted(folder.glob("frame_*.png"))
    result = _invoke("detect", *files, "--out-json", tmp_path / "r.json")
    assert result.exit_code == 0, result.output
    cx, cy = json.loads((tmp_path / "r.json").read_text())["centroid_xy"]
    assert 360 <= cx <= 500 and 230 <= cy <= 400


@pytest.mark.slow
def test_demo_runs_without_arguments(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = _invoke("demo")
    assert result.exit_code == 0, result.output
    assert "DR=" in result.output and "AFN=" in result.output
    assert (tmp_path / "gapflyt-demo" / "xi.png").exists()
    assert (tmp_path / "gapflyt-demo" / "overlay.png").exists()
    # The mission part: the default scene is easy, the vehicle must pass.
    assert "PASSED_THROUGH_GAP" in result.output
    for name in ("onboard.mp4", "trajectory.png", "flight.json"):
        assert (tmp_path / "gapflyt-demo" / name).stat().st_size > 0


@pytest.mark.slow
def test_bench_detect_json(tmp_path):
    out = tmp_path / "b.json"
    result = _invoke("bench", "detect", "--trials", 2, "--width", 144, "--height", 96, "--json", out)
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    for key in ("method", "trials", "seeds", "median_ms", "dr", "afn", "afp"):
        assert key in data
    assert data["trials"] == 2 and data["seeds"] == [0, 1]
    assert 0.0 <= data["dr"] <= 1.0
    table = _invoke("bench", "table", out)
    assert table.exit_code == 0 and "| TS2P (dis-balanced→dis-medium + auto) | 96×144 | 2 |" in table.output
    assert "FlowNet2 (paper)" in table.output
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    broken = _invoke("bench", "table", bad)
    assert broken.exit_code == EXIT_BAD_INPUT and "not valid JSON" in broken.output


def test_bench_rejects_bad_options():
    assert _invoke("bench", "detect", "--trials", 0).exit_code == EXIT_BAD_INPUT
    assert _invoke("bench", "detect", "--flow", "nope").exit_code == EXIT_BAD_INPUT


def test_bench_flow_on_flyingchairs(shared_data, tmp_path):
    data = shared_data("data", "flyingchairs-samples")
    result = _invoke("bench", "flow", "--data-dir", data, "--method", "dis-fast", "--json", tmp_path / "f.json")
    assert result.exit_code == 0, result.output
    rows = json.loads((tmp_path / "f.json").read_text())["rows"]
    assert {r["method"] for r in rows} == {"dis-fast"} and all(r["epe_px"] < 3.0 for r in rows)
    missing = _invoke("bench", "flow", "--data-dir", tmp_path)
    assert missing.exit_code == EXIT_BAD_INPUT


def test_user_text_prints_as_typed_not_as_markup(tmp_path):
    missing = tmp_path / "cam[left]" / "f.png"
    result = _invoke("detect", missing, missing)
    assert result.exit_code == EXIT_BAD_INPUT and str(missing) in result.output
    unknown = _invoke("bench", "detect", "--flow", "[bold]x")
    assert unknown.exit_code == EXIT_BAD_INPUT and "'[bold]x'" in unknown.output


def test_exit_statuses_are_importable_from_the_package():
    from gapflyt import cli

    assert (cli.EXIT_OK, cli.EXIT_MISSION_FAILED, cli.EXIT_BAD_INPUT, cli.EXIT_NO_GAP) == (0, 1, 2, 3)
