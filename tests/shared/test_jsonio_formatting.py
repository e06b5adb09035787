"""The shared JSON writer and number formatting."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gapflyt._shared.formatting import MISSING, format_number
from gapflyt._shared.jsonio import to_jsonable, write_json


def test_write_json_converts_numpy_and_paths_and_leaves_no_temporary(tmp_path):
    path = write_json(tmp_path / "sub" / "r.json", {"x": np.float32(1.5), "n": np.int64(3), "a": np.arange(2),
                                                    "p": Path("a/b"), "t": (np.bool_(True), None)})
    assert json.loads(path.read_text()) == {"x": 1.5, "n": 3, "a": [0, 1], "p": "a/b", "t": [True, None]}
    assert [p.name for p in path.parent.iterdir()] == ["r.json"]


def test_write_json_refuses_unknown_types_and_keeps_the_old_file(tmp_path):
    path = write_json(tmp_path / "r.json", {"ok": 1})
    with pytest.raises(TypeError, match="set"):
        write_json(path, {"bad": {1, 2}})
    assert json.loads(path.read_text()) == {"ok": 1}
    with pytest.raises(TypeError):
        to_jsonable(object())


@pytest.mark.parametrize(("value", "args", "text"), [
    (0.25, (2, " m"), "0.25 m"),
    ((1, 0.5), (1, " m"), "1.0 × 0.5 m"),
    (None, (2, " s"), MISSING),
    (math.nan, (), MISSING),
    (np.float32("inf"), (), MISSING),
    (np.float64(2.0), (0,), "2"),
])
def test_format_number(value, args, text):
    assert format_number(value, *args) == text
