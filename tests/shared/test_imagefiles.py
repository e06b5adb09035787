import cv2
import numpy as np
import pytest

from gapflyt._shared.imagefiles import read_image, write_mask_png
from gapflyt._shared.validation import as_gray_uint8, check_same_shape
from gapflyt.errors import InvalidInputError


def test_read_image_rgb_and_gray(tmp_path):
    rgb = np.zeros((20, 30, 3), np.uint8)
    rgb[..., 0] = 200  # red
    cv2.imwrite(str(tmp_path / "c.png"), rgb[..., ::-1])
    back = read_image(tmp_path / "c.png")
    assert back.shape == (20, 30, 3) and back[0, 0, 0] == 200 and back[0, 0, 2] == 0
    cv2.imwrite(str(tmp_path / "g.png"), np.full((20, 30), 7, np.uint8))
    assert read_image(tmp_path / "g.png").shape == (20, 30)


def test_read_image_16_bit(tmp_path):
    cv2.imwrite(str(tmp_path / "d.png"), np.full((20, 30), 65535, np.uint16))
    assert read_image(tmp_path / "d.png").max() == 255


@pytest.mark.parametrize("content", [b"", b"not an image at all"])
def test_read_image_rejects_garbage(tmp_path, content):
    p = tmp_path / "bad.png"
    p.write_bytes(content)
    with pytest.raises(InvalidInputError, match="cannot read"):
        read_image(p)


def test_read_image_missing_and_folder(tmp_path):
    with pytest.raises(InvalidInputError, match="not found"):
        read_image(tmp_path / "nope.png")
    with pytest.raises(InvalidInputError, match="is a folder"):
        read_image(tmp_path)


def test_write_mask_png(tmp_path):
    m = np.zeros((16, 16), bool)
    m[4:8, 4:8] = True
    write_mask_png(tmp_path / "sub" / "m.png", m)
    back = cv2.imread(str(tmp_path / "sub" / "m.png"), cv2.IMREAD_UNCHANGED)
    assert back.dtype == np.uint8 and set(np.unique(back)) == {0, 255}
    assert (back > 0).sum() == 16


@pytest.mark.parametrize(
    "bad, msg",
    [
        (None, "is None"),
        (np.zeros((0, 5)), "empty"),
        (np.zeros((20, 20, 2)), "expected"),
        (np.full((20, 20), np.nan), "NaN"),
        (np.full((20, 20), 3.0), r"expected \[0, 1\]"),
        (np.zeros((8, 40)), "at least"),
        (np.array([["a"] * 20] * 20), "dtype"),
    ],
)
def test_as_gray_uint8_rejects(bad, msg):
    with pytest.raises(InvalidInputError, match=msg):
        as_gray_uint8(bad, "frame")


def test_as_gray_uint8_converts():
    assert as_gray_uint8(np.ones((20, 20))).max() == 255
    rgb = np.zeros((20, 20, 3), np.uint8)
    rgb[..., 1] = 100
    assert as_gray_uint8(rgb)[0, 0] == round(0.587 * 100)


def test_check_same_shape_names_both():
    with pytest.raises(InvalidInputError, match="ref is 20x20 but b is 20x21"):
        check_same_shape([np.zeros((20, 20)), np.zeros((20, 21))], ["ref", "b"])
