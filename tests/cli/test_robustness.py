"""Bad options, bad paths and odd inputs: exit 2 with a message in the user's terms, before any work.

Every case must end within :data:`BEFORE_WORK_S`: a bound that rendering,
reading or a single flow would exceed, so a check that ran after the work
fails the test.
"""

import json
import os
import shutil
import sys
import time

import numpy as np
import pytest
from typer.testing import CliRunner

from gapflyt._shared.outputs import encode_png
from gapflyt.cli._common import write_outputs
from gapflyt.cli.app import app

runner = CliRunner()

#: Seconds a refused command may take: the checks run before any work.
BEFORE_WORK_S = 1.5


def _strict_load(path):
    def refuse(token):
        raise ValueError(f"non-strict JSON token {token}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


def _invoke(args, cwd):
    old = os.getcwd()
    os.chdir(cwd)
    try:
        t0 = time.perf_counter()
        result = runner.invoke(app, [str(a) for a in args])
        return result, time.perf_counter() - t0
    finally:
        os.chdir(old)


@pytest.fixture
def place(tmp_path):
    """A folder with a file, a sub-folder and a tiny valid PNG."""
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir").mkdir()
    rng = np.random.default_rng(0)
    (tmp_path / "a.png").write_bytes(encode_png(rng.integers(0, 255, (48, 64), np.uint8)))
    return tmp_path


REFUSED = [
    (["bench", "detect", "--first-seed", "-1"], "--first-seed"),
    (["bench", "detect", "--width", "0"], "0×384"),
    (["bench", "detect", "--height", "-5"], "576×-5"),
    (["bench", "detect", "--workers", "1000"], "--workers must be in 1.."),
    (["bench", "detect", "--trials", "0"], "--trials"),
    (["bench", "detect", "--n-frames", "1000"], "--n-frames"),
    (["bench", "detect", "--json", "dir"], "--json dir is a folder"),
    (["bench", "detect", "--json", "file/r.json"], "file is a file, not a folder"),
    (["bench", "fly", "--first-seed", "-5"], "--first-seed"),
    (["bench", "fly", "--speed", "2", "--speed", "99"], "--speed (m/s)"),
    (["bench", "fly", "--json", "dir"], "--json dir is a folder"),
    (["bench", "fly", "--workers", "1000"], "--workers"),
    (["fly", "--exposure-ms", "1e5"], "--exposure-ms"),
    (["fly", "--readout-ms", "1e9"], "--readout-ms"),
    (["fly", "--exposure-ms", "-5"], "got -5.0"),
    (["fly", "--out", "file"], "--out file exists and is not a folder"),
    (["fly", "--seed", "-1"], "--seed"),
    (["scene", "--width", "100000", "--height", "100000"], "100000×100000"),
    (["scene", "--width", "2500", "--height", "16"], "2500×16"),
    (["scene", "--out", "file"], "--out file"),
    (["scene", "--n-frames", "0"], "--n-frames"),
    (["track", "--frames", "100000"], "--frames"),
    (["track", "--frames", "1801"], "--frames must be at most 1800"),
    (["bench", "track", "--frames", "700"], "at most 600 at 576×384"),
    (["track", "--out", "file"], "--out file"),
    (["bench", "track", "--workers", "1000"], "--workers"),
    (["bench", "track", "--json", "dir"], "--json dir"),
    (["report", "--workers", "1000"], "--workers"),
    (["report", "--out", "file"], "--out file"),
    (["detect", "a.png", "a.png", "--out-mask", "dir"], "--out-mask dir is a folder"),
    (["detect", "a.png", "a.png", "--out-json", "dir"], "--out-json dir is a folder"),
    (["detect", "a.png", "a.png", "--out-xi", "file/xi.png"], "file is a file"),
    (["detect", "x[/].png", "a.png"], "x[/].png"),
    (["detect", "cam[left]/frame[v2].png", "a.png"], "cam[left]/frame[v2].png"),
]


@pytest.mark.parametrize(("args", "text"), REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_refused_before_any_work_with_exit_2(place, args, text):
    result, seconds = _invoke(args, place)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    assert text in result.output
    assert "Traceback" not in result.output
    assert seconds < BEFORE_WORK_S, f"refused only after {seconds:.1f} s"
    assert sorted(p.name for p in place.iterdir()) == ["a.png", "dir", "file"]  # nothing written


def test_named_pipe_input_is_refused_at_once(place):
    os.mkfifo(place / "pipe.png")
    result, seconds = _invoke(["detect", "pipe.png", "a.png"], place)
    assert result.exit_code == 2 and "not a regular file" in result.output
    assert seconds < BEFORE_WORK_S


def test_a_path_with_brackets_is_a_file_not_markup(place, shared_data):
    folder = place / "cam[left]"
    folder.mkdir()
    scene_b = shared_data("data", "gapflyt-real", "scene-b")
    shutil.copy(scene_b / "frame_0013.png", folder / "frame[v2].png")
    result, _ = _invoke(["detect", "cam[left]/frame[v2].png", scene_b / "frame_0015.png", "--out-json",
                         "r[1].json"], place)
    assert result.exit_code in (0, 3), result.output
    assert _strict_load(place / "r[1].json")["reference"].endswith("frame[v2].png")


def test_the_ray_hint_keeps_its_brackets(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    result, _ = _invoke(["report", "--executor", "ray", "--out", "r"], tmp_path)
    assert result.exit_code == 2
    assert "pip install 'gapflyt[ray]'" in result.output


def test_no_gap_removes_a_stale_mask_and_writes_nothing_else(tmp_path):
    (tmp_path / "mask.png").write_bytes(b"stale")
    write_outputs([(tmp_path / "r.json", lambda: b"{}"), (tmp_path / "mask.png", None), (None, lambda: b"x")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_an_encoding_failure_writes_no_output(tmp_path):
    (tmp_path / "old.json").write_text("old")

    def broken():
        return encode_png(np.zeros((2, 2, 7), np.uint8))  # 7 channels: cannot be a PNG

    result = runner.invoke(app_writing([(tmp_path / "old.json", lambda: b"new"), (tmp_path / "m.png", broken)]))
    assert result.exit_code == 2 and "nothing written" in result.output
    assert (tmp_path / "old.json").read_text() == "old" and not (tmp_path / "m.png").exists()


def app_writing(outputs):
    import typer

    probe = typer.Typer()

    @probe.command()
    def write() -> None:
        write_outputs(outputs)

    return probe


@pytest.mark.slow
def test_scene_into_the_folder_of_a_longer_scene_leaves_no_stale_frames(tmp_path):
    common = ["--width", "64", "--height", "48", "--out", "s"]
    assert _invoke(["scene", "--n-frames", "6", *common], tmp_path)[0].exit_code == 0
    assert len(list((tmp_path / "s").glob("frame_*.png"))) == 7
    assert _invoke(["scene", "--n-frames", "2", *common], tmp_path)[0].exit_code == 0
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == [
        "frame_00.png", "frame_01.png", "frame_02.png", "gt_mask.png", "scene.json"]
    assert _strict_load(tmp_path / "s" / "scene.json")["frames"] == ["frame_00.png", "frame_01.png", "frame_02.png"]


@pytest.mark.slow
def test_bench_detect_json_is_strict_and_complete(tmp_path):
    result, _ = _invoke(["bench", "detect", "--trials", "2", "--width", "72", "--height", "48", "--json", "b.json"],
                        tmp_path)
    assert result.exit_code == 0, result.output
    data = _strict_load(tmp_path / "b.json")
    assert data["partial"] is False and data["seeds_done"] == [0, 1] and data["trials"] == 2
