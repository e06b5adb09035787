"""``gapflyt fly`` and ``gapflyt bench fly``."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from gapflyt.cli.app import app

runner = CliRunner()


@pytest.mark.slow
def test_fly_writes_video_figure_and_report(tmp_path):
    out = tmp_path / "fly"
    result = runner.invoke(app, ["fly", "--seed", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "PASSED_THROUGH_GAP" in result.output
    assert (out / "onboard.mp4").stat().st_size > 10_000
    assert (out / "trajectory.png").stat().st_size > 10_000
    report = json.loads((out / "flight.json").read_text())
    assert report["status"] == "PASSED_THROUGH_GAP" and report["min_clearance_m"] > 0


@pytest.mark.slow
def test_bench_fly_json_has_the_promised_keys(tmp_path):
    path = tmp_path / "fly.json"
    result = runner.invoke(app, ["bench", "fly", "--trials", "1", "--first-seed", "2", "--json", str(path)])
    assert result.exit_code == 0, result.output
    data = json.loads(path.read_text())
    for key in ("trials", "speed_mps", "seeds", "success_rate", "ci95", "failures", "realtime_factor", "machine"):
        assert key in data
    assert data["trials"] == 1 and data["speed_mps"] == 2.5 and data["seeds"] == [2, 2]


def test_fly_rejects_unknown_shape_and_speed():
    assert runner.invoke(app, ["fly", "--shape", "banana"]).exit_code == 2
    assert runner.invoke(app, ["fly", "--speed", "0"]).exit_code == 2


def test_fly_rejects_negative_camera_effects():
    for option in ("--exposure-ms", "--readout-ms"):
        result = runner.invoke(app, ["fly", option, "-1"])
        assert result.exit_code == 2, result.output
        assert option in result.output and "got -1.0" in result.output  # the option's name and unit (ms)
    result = runner.invoke(app, ["bench", "fly", "--trials", "1", "--readout-ms", "-5"])
    assert result.exit_code == 2 and "--readout-ms" in result.output
