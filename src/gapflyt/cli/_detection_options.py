"""The detection options that ``gapflyt detect`` and ``gapflyt bench detect`` share."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from gapflyt.cli._common import exit_status_on_error, fail

__all__ = ["PresetOption", "FallbackFlowOption", "ScanFramesOption", "check_flow_name", "fallback_name", "check_refine_name",
           "detection_params"]

PresetOption = Annotated[
    Optional[str], typer.Option(help="default, accurate or fast; overrides --flow/--fallback-flow/--refine.")]
FallbackFlowOption = Annotated[
    str, typer.Option(help="Backend of a second attempt when nothing is found ('none' for one attempt).")]
ScanFramesOption = Annotated[int, typer.Option(help="N, scan frames besides the reference.")]


def check_flow_name(flow: str, allow_oracle: bool = False) -> None:
    """Exit with ``EXIT_BAD_INPUT`` unless `flow` names an available flow backend (or the oracle)."""
    from gapflyt.bench.detect import ORACLE_FLOW
    from gapflyt.flow.backends import available_methods

    valid = available_methods() + ([ORACLE_FLOW] if allow_oracle else [])
    if flow not in valid:
        fail(f"unknown flow method {flow!r}; valid: {', '.join(valid)}")


def fallback_name(name: str) -> str | None:
    """The ``--fallback-flow`` backend, None for ``none`` (one attempt)."""
    if name == "none":
        return None
    check_flow_name(name)
    return name


def check_refine_name(refine: str) -> str | bool:
    """The ``--refine`` method, False for ``none``."""
    from gapflyt.perception.refine import REFINE_METHODS

    if refine == "none":
        return False
    if refine not in REFINE_METHODS:
        fail(f"unknown refinement {refine!r}; valid: none, {', '.join(REFINE_METHODS)}")
    return refine


def detection_params(preset: str | None, **explicit):
    """The named preset's DetectionParams, or without one the defaults with the `explicit` options."""
    from dataclasses import replace

    from gapflyt.perception.detect import detection_preset

    with exit_status_on_error():
        if preset is not None:
            return detection_preset(preset)
        return replace(detection_preset("default"), **explicit)
