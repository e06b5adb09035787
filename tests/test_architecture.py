"""The architecture holds: one-way layers, no cycles, short functions, no ground truth on board."""

from __future__ import annotations

import ast
import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "gapflyt"
PROJECT = SRC.parents[1]

MAX_FUNCTION_LINES = 80
MAX_CLASS_LINES = 300

#: Functions and classes allowed to be longer, with the reason.
LONG_ALLOWED: dict[str, str] = {}


def _long_definitions() -> list[str]:
    found = []
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                length = node.end_lineno - node.lineno + 1
                limit = MAX_CLASS_LINES if isinstance(node, ast.ClassDef) else MAX_FUNCTION_LINES
                name = f"{path.relative_to(SRC).with_suffix('')}:{node.name}"
                if length > limit and name not in LONG_ALLOWED:
                    found.append(f"{name} ({length} lines > {limit})")
    return found


def test_no_long_functions_or_classes():
    assert _long_definitions() == []


def _tool(name: str) -> str:
    exe = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    if exe is None:
        pytest.skip(f"{name} is not installed (it comes with the test extra)")
    return exe


def test_import_contracts_hold():
    """Layers run one way, onboard code never imports the simulator, no import cycles (pyproject.toml)."""
    done = subprocess.run([_tool("lint-imports"), "--no-cache"], cwd=PROJECT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]


def test_ruff_is_clean():
    done = subprocess.run([_tool("ruff"), "check", "src", "tests"], cwd=PROJECT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout[-3000:]


def test_onboard_frames_carry_no_ground_truth():
    from gapflyt.vehicle.camera_mount import CameraFrame

    assert {f.name for f in dataclasses.fields(CameraFrame)} == {"index", "time_s", "image"}


def test_onboard_code_reads_no_ground_truth():
    """No onboard module mentions the renderer's truth fields."""
    onboard = ["perception", "track", "control", "mission", "vehicle"]
    offenders = []
    for package in onboard:
        for path in (SRC / package).rglob("*.py"):
            text = path.read_text(encoding="utf-8")
            for word in ("gap_mask", "gap_polygon", ".foreground.", "true_depth"):
                if word in text:
                    offenders.append(f"{path.relative_to(SRC)}: {word}")
    assert offenders == []
