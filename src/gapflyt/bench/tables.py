"""Markdown tables from benchmark JSON results (for BENCHMARKS.md and reports)."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from gapflyt._shared.formatting import format_number
from gapflyt.errors import InvalidInputError

__all__ = ["load_results", "detection_table_markdown", "flow_table_markdown"]

#: The paper's Table II rows (NVIDIA TX2 unless marked), for comparison.
PAPER_TABLE_II = [
    ("DSO (paper)", "50 (6 s init.)", 0.88, 0.20, 0.00),
    ("Stereo Depth (paper, TK1)", "100", 0.90, 0.17, 0.04),
    ("Stereo SLAM (paper, TK1)", "50 (12 s init.)", 0.91, 0.15, 0.00),
    ("MonoDepth (paper)", "970", 0.00, None, None),
    ("TS²P FlowNet2 (paper)", "1000", 0.93, 0.14, 0.02),
    ("TS²P SpyNet (paper)", "120", 0.74, 0.16, 0.05),
    ("TS²P DIS (paper)", "450", 0.62, 0.20, 0.04),
]


def load_results(paths: Iterable) -> list[dict]:
    """Read benchmark JSON files.

    Parameters
    ----------
    paths : iterable of str or Path
        Files written by ``gapflyt bench ... --json``.

    Returns
    -------
    list of dict
        One result per file, in the order of `paths`.

    Raises
    ------
    InvalidInputError
        Naming the file that is missing or not valid JSON.
    """
    out = []
    for p in paths:
        p = Path(p)
        try:
            out.append(json.loads(p.read_text()))
        except FileNotFoundError as exc:
            raise InvalidInputError(f"benchmark result not found: {p}") from exc
        except json.JSONDecodeError as exc:
            raise InvalidInputError(f"{p} is not valid JSON: {exc}") from exc
    return out


def detection_table_markdown(results: list[dict], with_paper: bool = True) -> str:
    """Table II analogue: method, image size, trials, median ms, DR, AFN, AFP, mean IoU.

    Parameters
    ----------
    results : list of dict
        Results of ``gapflyt bench detect --json``.
    with_paper : bool
        Append the paper's Table II rows (:data:`PAPER_TABLE_II`).

    Returns
    -------
    str
        A Markdown table, one row per result; "–" for a missing value.

    Raises
    ------
    InvalidInputError
        For a result that is not a detection benchmark's.

    References
    ----------
    .. [1] Sanket et al., "GapFlyt", RA-L 2018, Sec. IV-B, Table II.
    """
    lines = [
        "| Method | Image | Trials | Median run time (ms) | DR | AFN | AFP | mean IoU |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in results:
        if "dr" not in r:
            raise InvalidInputError(f"not a detection benchmark result (keys: {', '.join(sorted(r))})")
        h, w = r.get("image_size", ["?", "?"])
        lines.append(
            f"| {r['method']} | {h}×{w} | {r['trials']} | {r['median_ms']:.1f} | {r['dr']:.3f} | "
            f"{format_number(r['afn'])} | {format_number(r['afp'])} | {format_number(r.get('mean_iou'))} |"
        )
    if with_paper:
        for name, ms, dr, afn, afp in PAPER_TABLE_II:
            lines.append(f"| {name} | 384×576 | 150 | {ms} | {dr:.2f} | {format_number(afn, 2)} | "
                         f"{format_number(afp, 2)} | – |")
    return "\n".join(lines)


def flow_table_markdown(result: dict) -> str:
    """End-point error per flow backend and FlyingChairs pair.

    Parameters
    ----------
    result : dict
        Result of ``gapflyt bench flow --json`` (its ``rows``).

    Returns
    -------
    str
        A Markdown table: one row per backend, EPE (px) and run time (ms) per pair.

    Raises
    ------
    InvalidInputError
        For a result without ``rows``.
    """
    rows = result.get("rows")
    if rows is None:
        raise InvalidInputError("not a flow benchmark result (no 'rows')")
    pairs = sorted({r["pair"] for r in rows})
    methods = list(dict.fromkeys(r["method"] for r in rows))
    head = "| Method | " + " | ".join(f"EPE {p} (px)" for p in pairs) + " | " + " | ".join(f"ms {p}" for p in pairs) + " |"
    lines = [head, "| --- |" + " ---: |" * (2 * len(pairs))]
    for m in methods:
        by_pair = {r["pair"]: r for r in rows if r["method"] == m}
        cells = [f"{by_pair[p]['epe_px']:.3f}" if p in by_pair else "–" for p in pairs]
        cells += [f"{by_pair[p]['ms']:.0f}" if p in by_pair else "–" for p in pairs]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
