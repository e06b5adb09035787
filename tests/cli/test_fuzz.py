"""Fuzzing the command line: generated images, paths and option values never give a traceback.

Strategies draw image files (sizes, 8/16-bit, gray/RGB/RGBA, black, noise,
duplicated and shifted frames, non-image files), paths with rich markup and
non-ASCII characters, and option values (valid, out of range, not numbers,
NaN) for ``detect``, ``scene``, ``bench detect``, ``fly``, ``track`` and
``report``. Most ``detect`` cases are valid but odd scans (:func:`odd_scans`:
a textured wall moving over a farther one, at odd and small sizes, gray or
colour, 8 or 16 bits, PNG or JPEG, with duplicated, black, noise or
brightened frames among them) so that they reach a whole detection rather
than an early refusal. Every case must end with exit 0, 2 or 3, within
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


#: Frame sizes (W, H) of the odd scans: small, odd, wide and tall ones.
ODD_SCAN_SIZES = ((16, 16), (17, 23), (33, 65), (64, 48), (101, 77), (96, 96), (160, 120), (241, 180), (320, 240),
                  (300, 64))


def _texture(rng: np.random.Generator, kind: str, h: int, w: int) -> np.ndarray:
    """A float texture in [0, 1] of shape (h, w): smooth noise, stripes, checks or nearly flat."""
    import cv2

    if kind == "stripes":
        period = rng.uniform(3, 20)
        x = np.arange(w)[None, :] * np.cos(rng.uniform(0, np.pi)) + np.arange(h)[:, None] * rng.uniform(-1, 1)
        return 0.5 + 0.5 * np.sin(2 * np.pi * x / period)
    if kind == "checks":
        cell = int(rng.integers(2, 12))
        return ((np.arange(h)[:, None] // cell + np.arange(w)[None, :] // cell) % 2).astype(float)
    noise = rng.random((h, w))
    if kind == "flat":
        return 0.5 + 0.01 * noise
    smooth = cv2.GaussianBlur(noise, (0, 0), rng.uniform(0.5, 4))
    return (smooth - smooth.min()) / max(np.ptp(smooth), 1e-9)


@st.composite
def odd_scans(draw) -> tuple[list[np.ndarray], str]:
    """Frames of a valid but odd scan and the file ending to write them with.

    A near wall with a hole moves over a far wall (more pixels per frame
    for the near one: parallax); frames after the first are now and then a
    duplicate of the reference, all black, noise or brightened.
    """
    w, h = draw(st.sampled_from(ODD_SCAN_SIZES))
    if draw(st.booleans()):
        w, h = h, w
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    n = draw(st.integers(2, 5))
    near_step, far_step = draw(st.sampled_from([(3, 1), (5, 2), (2, 1), (8, 3), (1, 0)]))
    pad = near_step * n + 2
    near = _texture(rng, draw(st.sampled_from(["smooth", "smooth", "stripes", "checks", "flat"])), h, w + pad)
    far = _texture(rng, draw(st.sampled_from(["smooth", "smooth", "stripes", "checks"])), h, w + pad)
    hole = np.zeros((h, w + pad), bool)
    hh, hw = max(h // 3, 2), max(w // 3, 2)
    y0, x0 = int(rng.integers(0, h - hh + 1)), int(rng.integers(0, w - hw + 1))
    hole[y0:y0 + hh, x0:x0 + hw] = True
    colour = draw(st.sampled_from([None, 3]))
    bits16 = draw(st.sampled_from([False, False, False, True]))
    top = 65535 if bits16 else 255
    frames = []
    for k in range(n):
        view = np.where(np.roll(hole, k * near_step, axis=1), np.roll(far, k * far_step, axis=1),
                        np.roll(near * 0.8 + 0.1, k * near_step, axis=1))[:, pad // 2: pad // 2 + w]
        odd = draw(st.sampled_from(["none"] * 7 + ["duplicate", "black", "noise", "bright"])) if k else "none"
        if odd == "duplicate":
            view = frames[0].astype(float) / top if colour is None else frames[0][..., 0].astype(float) / top
        elif odd == "black":
            view = np.zeros_like(view)
        elif odd == "noise":
            view = rng.random(view.shape)
        elif odd == "bright":
            view = np.clip(view * 1.4 + 0.1, 0, 1)
        image = np.round(view * top).astype(np.uint16 if bits16 else np.uint8)
        frames.append(image if colour is None else np.dstack([image, image[::-1, ::-1] // 2 + top // 4, image]))
    ending = ".png" if bits16 else draw(st.sampled_from([".png", ".png", ".jpg"]))
    return frames, ending


@st.composite
def odd_scan_files(draw, folder: Path) -> list[str]:
    """An odd scan (:func:`odd_scans`) written as image files with unusual names."""
    frames, ending = draw(odd_scans())
    paths = []
    for k, image in enumerate(frames):
        name = f"{k}{draw(names)}{ending}"
        _write_image(folder / name, image)
        paths.append(name)
    return paths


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
    command = draw(st.sampled_from(["detect"] * 7 + ["scene", "bench-detect", "fly", "track", "report"]))
    if command == "detect" and draw(st.integers(0, 9)) < 7:
        # A valid but odd scan with valid options: it should reach a whole detection.
        files = draw(odd_scan_files(folder))
        return ["detect", *files, *_options(draw, {
            "--flow": st.sampled_from(["dis-fast", "dis-ultrafast", "dis-balanced", "farneback"]),
            "--refine": st.sampled_from(["none", "auto", "layers"]), "--preset": st.sampled_from(["fast"]),
            "--ref-index": st.integers(0, len(files) - 1).map(str),
            "--out-json": names.map(lambda n: n + ".json"), "--out-mask": names.map(lambda n: n + ".png")})]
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


#: Scans the fuzzing found that broke ``detect`` (frames as PNG files, ``fuzz_regressions/<case>/<k>.png``).
REGRESSIONS = Path(__file__).with_name("fuzz_regressions")


def _detect_regression(case: str, *options: str):
    frames = sorted((REGRESSIONS / case).glob("*.png"), key=lambda p: int(p.stem))
    return runner.invoke(app, ["detect", *map(str, frames), *options])


# Regressions the fuzz suite found (2026-12-15): a singular affine fit in the layers refinement, and a
# "found" opening that refinement emptied.
def test_a_tiny_16_bit_scan_with_the_fast_preset_gives_no_traceback():
    # 16×16 16-bit gray frames: the layers refinement fits an affine motion to samples on one line.
    result = _detect_regression("singular_fit", "--preset", "fast")
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert result.exit_code in ALLOWED_EXITS


def test_an_opening_that_refinement_empties_is_no_gap():
    # 16×16 colour frames, the last the reference: GrabCut leaves no pixel of the opening (issue 13, point 3).
    result = _detect_regression("empty_refinement", "--ref-index", "4")
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert result.exit_code in ALLOWED_EXITS, result.output
    assert "gap found: 0 px" not in result.output
    assert "nan" not in result.output.lower()
