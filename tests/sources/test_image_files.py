"""Image files, folders and globs as a frame source."""

import cv2
import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.sources import FrameSelection, image_paths, natural_key, open_source


def write_png(path, image):
    assert cv2.imwrite(str(path), np.ascontiguousarray(image[..., ::-1]))


@pytest.fixture
def folder(tmp_path, textures):
    for i in (0, 1, 2, 10, 11):
        write_png(tmp_path / f"frame{i}.png", textures[i % len(textures)])
    (tmp_path / "notes.txt").write_text("not an image")
    return tmp_path


def test_natural_order():
    names = ["frame10.png", "frame2.png", "frame1.png", "Frame3.png"]
    assert sorted(names, key=natural_key) == ["frame1.png", "frame2.png", "Frame3.png", "frame10.png"]
    assert sorted(["run10/0.png", "run2/0.png"], key=natural_key) == ["run2/0.png", "run10/0.png"]


def test_folder_and_glob_in_natural_order(folder):
    expected = ["frame0.png", "frame1.png", "frame2.png", "frame10.png", "frame11.png"]
    assert [p.name for p in image_paths(folder)] == expected
    assert [p.name for p in image_paths(str(folder / "frame*.png"))] == expected


def test_explicit_list_keeps_its_order(folder):
    paths = [folder / "frame10.png", folder / "frame0.png"]
    source = open_source(paths)
    assert source.source_kind == "images"
    assert [f.name for f in source] == ["frame10.png", "frame0.png"]


def test_selection_on_a_folder(folder, textures):
    source = open_source(folder, selection=FrameSelection(start=1, step=2))
    frames = list(source)
    assert [(f.index, f.name, f.time_s) for f in frames] == [(1, "frame1.png", None), (3, "frame10.png", None)]
    np.testing.assert_array_equal(frames[0].image, textures[1])
    assert any("ideal pinhole" in note for note in source.notes)


def test_reading_twice_gives_the_same_frames(folder):
    source = open_source(str(folder / "*.png"), selection=FrameSelection(frames=2))
    first, second = list(source), list(source)
    assert [f.name for f in first] == [f.name for f in second]
    np.testing.assert_array_equal(first[1].image, second[1].image)


def test_single_gray_file(tmp_path):
    gray = np.tile(np.arange(64, dtype=np.uint8), (48, 1))
    cv2.imwrite(str(tmp_path / "g.png"), gray)
    (frame,) = open_source(tmp_path / "g.png")
    assert frame.image.shape == (48, 64) and frame.image.dtype == np.uint8


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "missing.png", "not found"),
    (lambda d: str(d / "*.jpg"), "matches no file"),
    (lambda d: (d / "empty").mkdir() or d / "empty", "holds no image"),
])
def test_bad_specs(tmp_path, make, message):
    with pytest.raises(InvalidInputError, match=message):
        open_source(make(tmp_path))


def test_unreadable_and_empty_files(tmp_path, textures):
    write_png(tmp_path / "a1.png", textures[0])
    (tmp_path / "a2.png").write_bytes(b"")
    (tmp_path / "a3.png").write_bytes(b"garbage, not a PNG")
    frames = iter(open_source(tmp_path))
    assert next(frames).name == "a1.png"
    with pytest.raises(InvalidInputError, match="a2.png"):
        next(frames)
    with pytest.raises(InvalidInputError, match="a3.png"):
        list(open_source(tmp_path / "a3.png"))


def test_selection_errors_come_before_any_read(folder):
    with pytest.raises(InvalidInputError, match="past the end of the 5 image files"):
        open_source(folder, selection=FrameSelection(start=5))
    with pytest.raises(InvalidInputError, match="no frame times"):
        open_source(folder, selection=FrameSelection(start_time_s=1.0))


def test_topic_is_refused_for_images(folder):
    with pytest.raises(InvalidInputError, match="bags only"):
        open_source(folder, topic="/camera/image_raw")
