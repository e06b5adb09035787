"""``gapflyt report``: every section written, every referenced image present, executors agree."""

from __future__ import annotations

import functools
import json
import re

import pytest
from typer.testing import CliRunner

from gapflyt.bench.detect import (
    DetectionBenchConfig,
    detection_trial,
    run_detection_benchmark,
)
from gapflyt.bench.executor import run_trials
from gapflyt.cli import app
from gapflyt.report.config import PRESETS
from gapflyt.report.experiments import _scenario_sweep, _sweeps

runner = CliRunner()
SECTION_IDS = ("table-ii", "table-iii", "flight", "sweep-n", "sweep-zf", "sweep-size", "sweep-baseline",
               "textures", "real")


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    result = runner.invoke(app, ["report", "--preset", "tiny", "--out", str(out), "--workers", "2"])
    assert result.exit_code == 0, result.output
    return out


@pytest.mark.slow
def test_report_writes_every_section_and_its_images(tiny_report):
    html = (tiny_report / "report.html").read_text()
    md = (tiny_report / "report.md").read_text()
    for anchor in SECTION_IDS:
        assert f'id="{anchor}"' in html
    images = re.findall(r'<img src="([^"]+)"', html)
    assert len(images) >= 10
    for rel in images:
        assert not rel.startswith("/") and (tiny_report / rel).is_file(), rel
    for rel in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (tiny_report / rel).is_file(), rel
    # Trial counts, seeds, version and machine are stated.
    assert "trials per cell" in html and "seeds 0" in html and "gapflyt 0." in html and "logical cores" in html


@pytest.mark.slow
def test_report_numbers_equal_the_bench_command(tiny_report):
    results = json.loads((tiny_report / "results.json").read_text())
    cell = results["table_ii"][0]
    config = PRESETS["tiny"].base.with_method("dis-ultrafast", True)
    bench = run_detection_benchmark(trials=cell["trials"], first_seed=0, config=config)
    assert (bench["dr"], bench["afn"], bench["afp"]) == (cell["dr"], cell["afn"], cell["afp"])


def test_texture_scenarios_and_sweeps_cover_the_paper():
    full = PRESETS["full"]
    assert len(_scenario_sweep(full).cells) == 10
    values = {s.anchor: s.values for s in _sweeps(full)}
    assert values["sweep-n"] == [1, 2, 4, 8]
    assert values["sweep-zf"] == [1.5, 2.6, 3.0]
    assert values["sweep-size"] == ["384×576", "192×288", "96×144", "48×72", "32×48"]
    assert full.table_trials == 150


@pytest.mark.parametrize("args, message", [
    (["--workers", "0"], "--workers must be in 1.."),
    (["--executor", "dask"], "unknown executor"),
])
def test_bad_input_exits_2(tmp_path, args, message):
    result = runner.invoke(app, ["report", "--quick", "--out", str(tmp_path), *args])
    assert result.exit_code == 2
    assert message in result.output


@pytest.mark.slow
def test_executors_give_identical_results():
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'gapflyt[ray]')")
    import ray

    trial = functools.partial(detection_trial, config=DetectionBenchConfig(image_height=48, image_width=72))
    seeds = [0, 1, 2]
    local = run_trials(trial, seeds, workers=1, executor="local")
    try:
        on_ray = run_trials(trial, seeds, workers=2, executor="ray")
    finally:
        ray.shutdown()
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("ms", "timings_ms")} for r in rs]  # noqa: E731
    assert strip(on_ray) == strip(local)
