"""Size limits checked before work, output paths checked before work, atomic and strict outputs."""

import json
import math
import os

import numpy as np
import pytest

from gapflyt._shared import limits
from gapflyt._shared.imagefiles import read_image, write_mask_png
from gapflyt._shared.jsonio import write_json
from gapflyt._shared.outputs import atomic_write_bytes, check_output_file, check_output_folder
from gapflyt._shared.validation import as_gray_uint8
from gapflyt.errors import InvalidInputError


def _strict_load(path):
    def refuse(token):
        raise ValueError(f"non-strict JSON token {token}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


@pytest.mark.parametrize(("width", "height", "text"), [
    (100000, 100000, "100000×100000 px; each side must be at most 8192"),
    (8000, 8000, "64.0 Mpx"),
    (2500, 16, "156.2:1"),
    (15, 400, "15×400 px; each side must be at least 16"),
])
def test_image_size_limits_name_the_users_size(width, height, text):
    with pytest.raises(InvalidInputError, match=text):
        limits.check_image_size(width, height, "--width × --height")


def test_4k_and_the_default_size_pass():
    assert limits.check_image_size(3840, 2160) == (3840, 2160)
    assert limits.check_image_size(4096, 4096) == (4096, 4096)


def test_a_needle_thin_array_is_refused_before_conversion():
    # The detector would upsample the 16 px side 12x: refused in the user's size, not the internal one.
    with pytest.raises(InvalidInputError, match=r"reference is 8000×16 px"):
        as_gray_uint8(np.zeros((16, 8000), np.uint8), "reference")


def test_complex_input_and_the_float_range_message():
    with pytest.raises(InvalidInputError, match="real-valued"):
        as_gray_uint8(np.zeros((32, 32), complex))
    with pytest.raises(InvalidInputError, match=r"\[0, 1.004\]; expected \[0, 1\]"):
        as_gray_uint8(np.linspace(0, 1.004, 32 * 32).reshape(32, 32))


def test_sequence_budget_scales_with_the_frame_size():
    assert limits.check_sequence_size(600, 576, 384) == 600
    with pytest.raises(InvalidInputError, match=r"at most 600 at 576×384"):
        limits.check_sequence_size(601, 576, 384, "--frames")
    with pytest.raises(InvalidInputError, match=r"--frames must be in 2..1800, got 100000"):
        limits.check_sequence_size(100000, 64, 64, "--frames")


def test_workers_bound_names_the_cpu_count():
    assert limits.check_workers(1) == 1
    with pytest.raises(InvalidInputError, match=rf"1..{4 * os.cpu_count()}"):
        limits.check_workers(1000, "--workers")
    with pytest.raises(InvalidInputError):
        limits.check_workers(0)
    with pytest.raises(InvalidInputError):
        limits.check_workers(True)


def test_output_checks_create_nothing_and_refuse_bad_places(tmp_path):
    (tmp_path / "file").write_text("x")
    assert check_output_file(tmp_path / "new" / "deeper" / "a.json") == tmp_path / "new" / "deeper" / "a.json"
    assert not (tmp_path / "new").exists()
    with pytest.raises(InvalidInputError, match="is a folder"):
        check_output_file(tmp_path, "--out-json")
    with pytest.raises(InvalidInputError, match="is a file, not a folder"):
        check_output_file(tmp_path / "file" / "a.json", "--out-mask")
    with pytest.raises(InvalidInputError, match="exists and is not a folder"):
        check_output_folder(tmp_path / "file", "--out")
    os.mkfifo(tmp_path / "pipe")
    with pytest.raises(InvalidInputError, match="not a regular file"):
        check_output_file(tmp_path / "pipe")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_unwritable_folder_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(InvalidInputError, match="not writable"):
            check_output_file(locked / "a.json")
    finally:
        locked.chmod(0o700)


def test_named_pipe_input_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "frame.png")
    with pytest.raises(InvalidInputError, match="not a regular file"):
        read_image(tmp_path / "frame.png")


def test_write_json_is_strict(tmp_path):
    path = write_json(tmp_path / "r.json", {"a": math.nan, "b": np.float32("inf"), "c": np.array([1.0, np.nan]),
                                            "d": [-math.inf, 2.5], "name": "cam[left] ü"})
    assert _strict_load(path) == {"a": None, "b": None, "c": [1.0, None], "d": [None, 2.5], "name": "cam[left] ü"}


def test_atomic_write_leaves_the_old_file_on_failure(tmp_path):
    path = atomic_write_bytes(tmp_path / "m.png", b"old")
    with pytest.raises(InvalidInputError):
        write_mask_png(path, np.zeros((0, 3, 7, 2), bool))  # cannot be encoded
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.png"]
