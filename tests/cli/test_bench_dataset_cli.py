"""``gapflyt bench dataset`` on a folder written here, and its bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from gapflyt import sim
from gapflyt.bench.dataset import write_labelled_scene
from gapflyt.cli import EXIT_BAD_INPUT, app

runner = CliRunner()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("scenes")
    frames, ref_i = sim.simulate_scan(sim.random_scene(seed=3), n_frames=4, width=288, height=192, seed=3)
    others = [f.image for i, f in enumerate(frames) if i != ref_i]
    write_labelled_scene(root / "gap", frames[ref_i].image, others, [frames[ref_i].gap_mask], expect="gap")
    (root / "index.json").write_text(json.dumps([{"name": "gap", "expect": "gap", "what": "rendered"}]))
    return root


@pytest.mark.slow
def test_bench_dataset_prints_rows_and_writes_the_promised_json(dataset, tmp_path):
    out = tmp_path / "r.json"
    result = runner.invoke(app, ["bench", "dataset", str(dataset), "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "passed 1/1" in result.output
    data = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    for key in ("scenes", "passed", "dr", "afn", "afp", "none_correct", "partial_correct", "rows"):
        assert key in data
    assert data["scenes"] == 1 and data["rows"][0]["name"] == "gap" and data["dr"] == 1.0


def test_bench_dataset_bad_input_exits_2_and_writes_nothing(dataset, tmp_path):
    out = tmp_path / "r.json"
    missing = runner.invoke(app, ["bench", "dataset", str(tmp_path / "nowhere"), "--json", str(out)])
    assert missing.exit_code == EXIT_BAD_INPUT and "not found" in missing.output
    (tmp_path / "empty").mkdir()
    empty = runner.invoke(app, ["bench", "dataset", str(tmp_path / "empty")])
    assert empty.exit_code == EXIT_BAD_INPUT and "no scene" in empty.output
    bad_preset = runner.invoke(app, ["bench", "dataset", str(dataset), "--preset", "nope"])
    assert bad_preset.exit_code == EXIT_BAD_INPUT and "preset" in bad_preset.output
    assert not out.exists()
    assert np.all([not p.name.endswith(".tmp") for p in tmp_path.iterdir()])


@pytest.mark.slow
def test_bench_invariance_prints_the_table_and_writes_the_json(dataset, tmp_path):
    out = tmp_path / "inv.json"
    result = runner.invoke(app, ["bench", "invariance", str(dataset), "--jpeg-quality", "95", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "same main gap, of 1 scenes with a gap" in result.output
    data = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert data["jpeg_quality"] == 95 and data["compared"] == 1
    assert set(data["variants"]) == {"bgr", "gray", "reversed", "jpeg"}
    assert set(data["rows"][0]["iou"]) == {"bgr", "gray", "reversed", "jpeg"}


def test_bench_invariance_bad_input_exits_2_and_writes_nothing(dataset, tmp_path):
    out = tmp_path / "inv.json"
    bad_quality = runner.invoke(app, ["bench", "invariance", str(dataset), "--jpeg-quality", "0", "--json", str(out)])
    assert bad_quality.exit_code == EXIT_BAD_INPUT and "--jpeg-quality" in bad_quality.output
    missing = runner.invoke(app, ["bench", "invariance", str(tmp_path / "nowhere"), "--json", str(out)])
    assert missing.exit_code == EXIT_BAD_INPUT and "not found" in missing.output
    assert not out.exists()
