"""Fuzzing the command line: generated images, paths and option values never give a traceback.

Strategies draw image files (sizes, 8/16-bit, gray/RGB/RGBA, black, noise,
duplicated and shifted frames, non-image files), paths with rich markup and
non-ASCII characters, and option values (valid, out of range, not numbers,
NaN) for ``detect``, ``scene``, ``bench detect``, ``fly``, ``track`` and
``report``. Every case must end with exit 0, 2 or 3, within
:data:`CASE_SECONDS` and :data:`CASE_PEAK_MB` of traced memory.

The test runs :data:`EXAMPLES` cases (``GAPFLYT_FUZZ_EXAMPLES`` changes it);
``benchmarks/fuzz_cli.py`` runs the same strategy for 2,000 cases and counts
tracebacks and hangs instead of stopping at the first.
"""

from __future__ import annotations

import os
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from gapflyt.cli.app import app

EXAMPLES = int(os.environ.get("GAPFLYT_FUZZ_EXAMPLES", "100"))
#: Wall-clock bound of one case, seconds.
CASE_SECONDS = 30.0
#: Bound of the memory traced during one case (NumPy and Python allocations), MB.
CASE_PEAK_MB = 400.0
#: Exit statuses a command may end with: success, bad input, no gap.
ALLOWED_EXITS = (0, 2, 3)

runner = CliRunner()

# Characters that rich would read as markup, path and shell specials, and non-ASCII.
NAME_ALPHABET = "ab01[]/\\()ü€é ._-=:'\"#%"
names = st.text(st.sampled_from([c for c in NAME_ALPHABET if c != "/"]), min_size=1, max_size=12).filter(
    lambda s: s not in (".", ".."))
ints = st.one_of(st.integers(-3, 3), st.sampled_from([16, 48, 64, 100000, 2**40, -(2**40)]))
option_numbers = st.one_of(ints.map(str), st.sampled_from(["abc", "", "1e400", "nan", "-inf", "1.5", "0x10"]))
floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([-5.0, 0.0, 1e5, 1e9]))


@st.composite
def images(draw, reference: np.ndarray | None = None):
    """An image array: noise, black, constant, a duplicate or a shifted copy of `reference`."""
    kind = draw(st.sampled_from(["noise", "black", "constant", "duplicate", "shifted"]))
    if reference is not None and kind in ("duplicate", "shifted"):
        if kind == "duplicate":
            return reference.copy()
        return np.roll(reference, draw(st.integers(1, 6)), axis=1)
    h = draw(st.sampled_from([4, 15, 16, 24, 48, 64, 96]))
    w = draw(st.sampled_from([4, 16, 40, 64, 96, 200]))
    channels = draw(st.sampled_from([None, 3, 4]))
    dtype = draw(st.sampled_from([np.uint8, np.uint16]))
    shape = (h, w) if channels is None else (h, w, channels)
    top = np.iinfo(dtype).max
    if kind == "black":
        return np.zeros(shape, dtype)
    if kind == "constant":
        return np.full(shape, draw(st.integers(0, top)), dtype)
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    return rng.integers(0, top, shape, dtype=dtype, endpoint=True)


def _write_image(path: Path, image: np.ndarray) -> None:
    import cv2

    arr = np.ascontiguousarray(image[..., ::-1] if image.ndim == 3 else image)  # OpenCV writes BGR
    try:  # a .txt file holds a PNG; a JPEG of 16-bit or RGBA pixels cannot be written and holds garbage
        ok, buf = cv2.imencode(".jpg" if path.suffix == ".jpg" else ".png", arr)
    except cv2.error:
        ok = False
    path.write_bytes(buf.tobytes() if ok else b"not an image")


@st.composite
def input_files(draw, folder: Path) -> list[str]:
    """2–5 files for ``detect``: images, and now and then a garbage, empty or missing file."""
    n = draw(st.integers(1, 5))
    paths, reference = [], None
    for k in range(n):
        name = f"{k}{draw(names)}{draw(st.sampled_from(['.png', '.png', '.jpg', '.txt']))}"
        path = folder / name
        special = draw(st.sampled_from(["image"] * 6 + ["empty", "garbage", "missing"]))
        if special == "image":
            image = draw(images(reference))
            reference = image if reference is None else reference
            _write_image(path, image)
        elif special == "empty":
            path.write_bytes(b"")
        elif special == "garbage":
            path.write_bytes(draw(st.binary(max_size=64)))
        paths.append(name)
    return paths


def _options(draw, spec: dict) -> list[str]:
    """A random subset of `spec` (option -> strategy of its value)."""
    args = []
    for option, values in spec.items():
        if draw(st.booleans()):
            args += [option, draw(values)]
    return args


@st.composite
def cli_cases(draw, folder: Path) -> list[str]:
    """The arguments of one command line; files it needs are written into `folder`."""
    out_paths = st.one_of(names.map(lambda n: n + ".json"), st.sampled_from([".", "sub/x.json", "0[a]"]))
    command = draw(st.sampled_from(["detect"] * 4 + ["scene", "bench-detect", "fly", "track", "report"]))
    if command == "detect":
        flows = st.sampled_from(["dis-fast", "dis-ultrafast", "farneback", "nope", "[red]x", ""])
        return ["detect", *draw(input_files(folder)), *_options(draw, {
            "--flow": flows, "--fallback-flow": st.sampled_from(["none", "dis-fast", "x[/]"]),
            "--refine": st.sampled_from(["none", "auto", "layers", "bogus"]),
            "--preset": st.sampled_from(["fast", "nope"]), "--ref-index": option_numbers,
            "--frames": option_numbers, "--step": option_numbers, "--out-json": out_paths,
            "--out-mask": out_paths.map(lambda p: p.replace(".json", ".png")), "--out-xi": out_paths})]
    if command == "scene":
        small = st.sampled_from(["-5", "0", "8", "16", "48", "100000", "abc"])
        return ["scene", *_options(draw, {"--width": small, "--height": small,
                                          "--n-frames": st.sampled_from(["-1", "0", "1", "2", "99"]),
                                          "--seed": option_numbers}), "--out", draw(names)]
    if command == "bench-detect":
        tiny = st.sampled_from(["-5", "0", "16", "48", "9000"])
        return ["bench", "detect", "--trials", draw(st.sampled_from(["0", "1", "-1", "x"])), "--width",
                draw(tiny), "--height", draw(tiny), *_options(draw, {
                    "--workers": st.sampled_from(["0", "1", "1000"]), "--first-seed": option_numbers,
                    "--n-frames": st.sampled_from(["0", "1", "2", "500"]), "--json": out_paths,
                    "--flow": st.sampled_from(["oracle", "nope", "dis-fast"])})]
    # Commands that would run a whole mission, approach or report get at least one bad value.
    bad = {"fly": ("--exposure-ms", st.sampled_from(["-5", "1e5", "nan", "inf", "x"])),
           "track": ("--frames", st.sampled_from(["-1", "1", "100000", "x"])),
           "report": ("--workers", st.sampled_from(["0", "1000", "-3", "x"]))}[command]
    extra = {"fly": {"--speed": floats.map(str), "--readout-ms": floats.map(str), "--seed": option_numbers},
             "track": {"--width": option_numbers, "--height": option_numbers, "--seed": option_numbers},
             "report": {"--out": names, "--executor": st.sampled_from(["local", "ray[x]", "dask"])}}[command]
    return [command, bad[0], draw(bad[1]), *_options(draw, extra)]


def run_case(args: list[str], folder: Path) -> tuple[int, BaseException | None, float, float, str]:
    """Run ``gapflyt ARGS`` in `folder`: (exit status, unexpected exception, seconds, traced peak MB, output)."""
    old = os.getcwd()
    os.chdir(folder)
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        result = runner.invoke(app, args)
    finally:
        seconds = time.perf_counter() - t0
        peak_mb = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        os.chdir(old)
    unexpected = None if result.exception is None or isinstance(result.exception, SystemExit) else result.exception
    return result.exit_code, unexpected, seconds, peak_mb, result.output


@pytest.mark.slow
@settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.data_too_large])
@given(data=st.data())
def test_generated_command_lines_never_end_in_a_traceback(tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("case")
    args = data.draw(cli_cases(folder), label="args")
    code, unexpected, seconds, peak_mb, output = run_case(args, folder)
    assert unexpected is None, f"{args}: {type(unexpected).__name__}: {unexpected}"
    assert code in ALLOWED_EXITS, f"{args} exited {code}: {output[-500:]}"
    assert "Traceback" not in output
    assert seconds < CASE_SECONDS, f"{args} took {seconds:.1f} s"
    assert peak_mb < CASE_PEAK_MB, f"{args} traced {peak_mb:.0f} MB"
