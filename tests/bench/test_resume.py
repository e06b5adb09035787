"""``--resume``: an interrupted benchmark continues from its partial JSON and gives the uninterrupted result."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from gapflyt.bench.executor import run_trials
from gapflyt.bench.resume import load_resume
from gapflyt.cli import EXIT_BAD_INPUT, app
from gapflyt.errors import InvalidInputError

runner = CliRunner()


def _square(seed: int) -> dict:
    return {"seed": seed, "value": seed * seed}


def test_finished_seeds_are_not_run_again():
    seen = []
    done = {1: {"seed": 1, "value": "kept"}}
    results = run_trials(_square, [0, 1, 2], done=done, on_result=seen.append)
    assert [r["value"] for r in results] == [0, "kept", 4]
    assert len(seen) == 3  # the progress counts the resumed trial too


def _write(path, data) -> str:
    path.write_text(json.dumps(data))
    return str(path)


def test_load_resume_checks_settings_and_seeds(tmp_path):
    config = {"n": 4}
    partial = {"partial": True, "config": config, "per_trial": [{"seed": 3, "x": 1}]}
    path = _write(tmp_path / "p.json", partial)
    assert load_resume(path, seeds=[3, 4], config=config) == {3: {"seed": 3, "x": 1}}
    with pytest.raises(InvalidInputError, match="other settings"):
        load_resume(path, seeds=[3, 4], config={"n": 5})
    with pytest.raises(InvalidInputError, match="outside this run"):
        load_resume(path, seeds=[4, 5], config=config)
    with pytest.raises(InvalidInputError, match="not a benchmark"):
        load_resume(_write(tmp_path / "bad.json", [1, 2]), seeds=[3], config=config)
    (tmp_path / "garbage.json").write_text("{not json")
    with pytest.raises(InvalidInputError, match="not a benchmark"):
        load_resume(tmp_path / "garbage.json", seeds=[3], config=config)
    with pytest.raises(InvalidInputError, match="cannot read"):
        load_resume(tmp_path / "missing.json", seeds=[3], config=config)


def test_a_flight_sweep_resumes_speed_by_speed(tmp_path):
    config = {"speed": 2.5}
    sweep = {"sweep": [{"speed_mps": 2.5, "config": config, "per_trial": [{"seed": 0}]}], "partial": True}
    path = _write(tmp_path / "s.json", sweep)
    assert load_resume(path, seeds=[0, 1], config=config, speed_mps=2.5) == {0: {"seed": 0}}
    assert load_resume(path, seeds=[0, 1], config={"speed": 4.0}, speed_mps=4.0) == {}


@pytest.mark.slow
def test_bench_detect_resumed_equals_uninterrupted(tmp_path):
    args = ["bench", "detect", "--trials", "3", "--width", "144", "--height", "96"]
    full = tmp_path / "full.json"
    assert runner.invoke(app, [*args, "--json", str(full)]).exit_code == 0
    data = json.loads(full.read_text())
    partial = dict(data, per_trial=data["per_trial"][:1], partial=True)
    part = _write(tmp_path / "part.json", partial)
    resumed = tmp_path / "resumed.json"
    result = runner.invoke(app, [*args, "--resume", part, "--json", str(resumed)])
    assert result.exit_code == 0, result.output
    strip = [{k: v for k, v in r.items() if not k.endswith("ms")} for r in json.loads(resumed.read_text())["per_trial"]]
    assert strip == [{k: v for k, v in r.items() if not k.endswith("ms")} for r in data["per_trial"]]
    other = runner.invoke(app, ["bench", "detect", "--trials", "3", "--resume", part])
    assert other.exit_code == EXIT_BAD_INPUT and "other settings" in other.output
