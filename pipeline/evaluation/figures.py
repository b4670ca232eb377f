"""The evaluate stage's figures: AUC heatmaps (thesis Fig. 14 right), ROC curves of chosen cells, and
predicted-vs-true grids of sample frames (thesis Fig. 13/22). Distance rows run far (top) to near."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.patches import Rectangle

from pipeline.runtime.atomic import save_figure

UNKNOWN_COLOUR = "#bbbbbb"


def range_labels(range_edges: np.ndarray) -> list[str]:
    """Column labels: the centre angle of each range in degrees (positive = left)."""
    centres = np.rad2deg((range_edges[:-1] + range_edges[1:]) / 2)
    return [f"{c:+.0f}°" for c in centres]


def far_to_near(distances: np.ndarray) -> np.ndarray:
    """Row order that puts the farthest distance at the top, whatever order the file stores them in."""
    return np.argsort(distances)[::-1]


def _grid(ax: Axes, values: np.ndarray, known: np.ndarray, distances: np.ndarray, range_edges: np.ndarray,
          annotate: bool, cmap: str = "viridis") -> AxesImage:
    """Draw a (P, R) grid far-to-near with unknown cells hatched grey; returns the image for a colorbar."""
    rows = far_to_near(distances)
    shown = np.ma.masked_where(~known[rows], values[rows])
    ax.set_facecolor(UNKNOWN_COLOUR)
    image = ax.imshow(shown, cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto", interpolation="nearest")
    for y, p in enumerate(rows):
        for r in range(values.shape[1]):
            if not known[p, r]:
                ax.add_patch(Rectangle((r - 0.5, y - 0.5), 1, 1, fill=False, hatch="xx", edgecolor="#777777",
                                       lw=0))
            if annotate:  # an undefined AUC prints as "nan" on its hatched cell
                ax.text(r, y, f"{values[p, r]:.2f}", ha="center", va="center", fontsize=6)
    ax.set_xticks(range(values.shape[1]), range_labels(range_edges), fontsize=7)
    ax.set_yticks(range(len(rows)), [f"{distances[p]:.2f}" for p in rows], fontsize=6)
    return image


def plot_auc_heatmaps(path: Path, grids: dict[str, np.ndarray], distances: np.ndarray,
                      range_edges: np.ndarray) -> None:
    """One annotated AUC grid per split; NaN cells (one class or no known label) hatched and named."""
    fig = Figure(figsize=(4.2 * len(grids) + 0.8, 0.3 * len(distances) + 2.0), layout="constrained")
    axes = fig.subplots(1, len(grids), squeeze=False)[0]
    images = []
    for ax, (name, auc) in zip(axes, grids.items(), strict=True):
        images.append(_grid(ax, auc, np.isfinite(auc), distances, range_edges, annotate=True, cmap="RdYlGn"))
        ax.set(title=f"AUC, {name} (mean {np.nanmean(auc):.3f})" if np.isfinite(auc).any() else name,
               xlabel="range (centre angle, + = left)", ylabel="distance (m)")
    fig.colorbar(images[-1], ax=list(axes), shrink=0.8, label="ROC AUC (hatched: undefined)")
    save_figure(fig, path, dpi=130)


def plot_roc(path: Path, curves: dict[str, tuple[np.ndarray, np.ndarray, float]]) -> None:
    """ROC curves, one per cell: name -> (fpr, tpr, auc)."""
    fig = Figure(figsize=(5, 5), layout="tight")
    ax = fig.subplots()
    for name, (fpr, tpr, auc) in curves.items():
        ax.plot(fpr, tpr, label=f"{name} (AUC {auc:.3f})")
    ax.plot([0, 1], [0, 1], color="grey", ls="--", lw=0.8)
    ax.set(xlabel="false positive rate", ylabel="true positive rate", title="ROC of selected cells (val)",
           xlim=(0, 1), ylim=(0, 1.01))
    ax.legend(fontsize=7, loc="lower right")
    save_figure(fig, path, dpi=120)


def plot_predictions(path: Path, images: np.ndarray, probs: np.ndarray, labels: np.ndarray, mask: np.ndarray,
                     distances: np.ndarray, range_edges: np.ndarray, titles: list[str]) -> None:
    """Per sample frame: the camera image, the predicted probabilities and the labels (unknown hatched)."""
    n = len(images)
    fig = Figure(figsize=(9, 2.4 * n), layout="constrained")
    axes = fig.subplots(n, 3, squeeze=False)
    all_known = np.ones(probs.shape[1:], dtype=bool)
    for i in range(n):
        axes[i, 0].imshow(images[i])
        axes[i, 0].set_axis_off()
        axes[i, 0].set_title(titles[i], fontsize=8)
        image = _grid(axes[i, 1], probs[i], all_known, distances, range_edges, annotate=False)
        axes[i, 1].set_title("prediction", fontsize=8)
        _grid(axes[i, 2], labels[i].astype(float), mask[i], distances, range_edges, annotate=False)
        axes[i, 2].set_title("truth (hatched: unknown)", fontsize=8)
        fig.colorbar(image, ax=axes[i, 1:].tolist(), shrink=0.8)
    save_figure(fig, path, dpi=100)
