"""PNG figures of the report (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["detection_panels", "image_grid", "plot_sweep", "plot_success_rate"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    _pyplot().close(fig)


def detection_panels(example: dict) -> list[np.ndarray]:
    """Input, Ξ and the overlay (green G∩O, yellow G∩O′, red G′∩O) of one example.

    `example` holds ``image``, ``xi`` (or None when TS²P refused the scan),
    ``opening``, ``contour`` and ``gap_mask`` (None for real frames, whose
    overlay then shows O alone).
    """
    from gapflyt.viz.detection import overlay_detection, overlay_opening, xi_to_color

    image = example["image"]
    if example.get("xi") is None:
        blank = np.full_like(image, 255)
        return [image, blank, blank]
    if example.get("gap_mask") is None:
        overlay = overlay_opening(image, example["opening"], contour=example["contour"])
    else:
        overlay = overlay_detection(image, example["gap_mask"], example["opening"], contour=example["contour"])
    return [image, xi_to_color(example["xi"]), overlay]


def image_grid(rows: Sequence[tuple[str, Sequence[np.ndarray]]], column_titles: Sequence[str], path: Path,
               panel_width_in: float = 3.0) -> None:
    """A grid of RGB images: one labelled row per entry of `rows`.

    Parameters
    ----------
    rows : sequence of (label, images)
        Every row has ``len(column_titles)`` images (any sizes).
    column_titles : sequence of str
    path : Path
        PNG to write.
    """
    plt = _pyplot()
    n_rows, n_cols = len(rows), len(column_titles)
    aspect = max(img.shape[0] / img.shape[1] for _, imgs in rows for img in imgs)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(panel_width_in * n_cols, panel_width_in * aspect * n_rows + 0.4),
                             squeeze=False)
    for r, (label, images) in enumerate(rows):
        for c, img in enumerate(images):
            ax = axes[r][c]
            ax.imshow(img, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(column_titles[c], fontsize=10)
            if c == 0:
                ax.set_ylabel(label, fontsize=9)
    fig.tight_layout()
    _save(fig, path)


def plot_sweep(values: Sequence, results: Sequence[dict], xlabel: str, title: str, path: Path) -> None:
    """DR, AFN, AFP and mean IoU of detection benchmark results against a swept value.

    Parameters
    ----------
    values : sequence
        The swept values; the x axis is categorical (image sizes, scenario
        numbers), one tick per value.
    results : sequence of dict
        One detection benchmark result (``dr``, ``afn``, ``afp``,
        ``mean_iou``) per value.
    xlabel, title : str
    path : Path
        PNG to write.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    x = np.arange(len(values))
    for key, label, style in (("dr", "DR", "o-"), ("mean_iou", "mean IoU", "s--"), ("afn", "AFN", "v:"),
                              ("afp", "AFP", "^:")):
        ax.plot(x, [r[key] for r in results], style, label=label)
    ax.set_xticks(x, [str(v) for v in values])
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(xlabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    _save(fig, path)


def plot_success_rate(speeds: Sequence[float], rates: Sequence[float], intervals: Sequence[Sequence[float]],
                      path: Path, paper_rate: float | None = None, paper_speed: float | None = None) -> None:
    """Flight success rate against forward speed, with 95 % intervals and the paper's figure.

    Parameters
    ----------
    speeds : sequence of float
        Forward speeds, m/s.
    rates : sequence of float
        Success rate at each speed, in [0, 1].
    intervals : sequence of (float, float)
        The 95 % interval (low, high) of each rate.
    path : Path
        PNG to write.
    paper_rate, paper_speed : float, optional
        The paper's result (success rate, its highest speed in m/s), drawn as a star.

    References
    ----------
    .. [1] Sanket et al., "GapFlyt", RA-L 2018, Sec. IV-B (85 % of 150 flights).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    lo = [r - i[0] for r, i in zip(rates, intervals)]
    hi = [i[1] - r for r, i in zip(rates, intervals)]
    ax.errorbar(speeds, rates, yerr=[lo, hi], fmt="o-", capsize=3, label="gapflyt (simulated)")
    if paper_rate is not None:
        ax.plot([paper_speed], [paper_rate], "r*", markersize=12, label="paper (150 real flights, ≤ 2.5 m/s)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("forward speed (m/s)")
    ax.set_ylabel("success rate")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
