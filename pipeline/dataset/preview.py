"""The dataset preview: sample frames, each beside its label grid (rows = distances, far at the top
as in the thesis' Fig. 13; columns = ranges, left to right), unknown cells hatched grey."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pipeline.runtime.atomic import save_figure

_SCALE = 2  # frames are drawn at twice their size
_CELL_WIDTH = 14  # pixels per range column of a grid
_GAP = 10  # pixels between tiles, and between a frame and its grid
_WHITE = np.array([255, 255, 255])
_FREE, _OBSTACLE = _WHITE, np.array([214, 39, 40])
_UNKNOWN, _HATCH = np.array([200, 200, 200]), np.array([120, 120, 120])


def label_grid_image(labels: np.ndarray, mask: np.ndarray, cell_height: int, cell_width: int) -> np.ndarray:
    """(P, R) labels as an RGB picture, farthest distance in the top row, unknown cells hatched."""
    colours = np.where(labels[..., None].astype(bool), _OBSTACLE, _FREE)
    cells = np.repeat(np.repeat(colours[::-1], cell_height, axis=0), cell_width, axis=1)
    unknown = np.repeat(np.repeat(~mask[::-1], cell_height, axis=0), cell_width, axis=1)
    rows, cols = np.indices(unknown.shape)
    cells[unknown] = _UNKNOWN
    cells[unknown & ((rows + cols) % 4 == 0)] = _HATCH
    cells[::cell_height, :] = cells[::cell_height, :] * 0.85  # faint row lines: the distances
    return cells.astype(np.uint8)


def _tile(image: np.ndarray, labels: np.ndarray, mask: np.ndarray) -> np.ndarray:
    frame = np.repeat(np.repeat(image, _SCALE, axis=0), _SCALE, axis=1)
    height = frame.shape[0]
    grid = label_grid_image(labels, mask, max(1, height // labels.shape[0]), _CELL_WIDTH)
    tile = np.full((height, frame.shape[1] + _GAP + grid.shape[1], 3), 255, dtype=np.uint8)
    tile[:, :frame.shape[1]] = frame
    tile[height - grid.shape[0]:, frame.shape[1] + _GAP:] = grid  # bottom-aligned: 0 m at the bottom
    return tile


def write_preview(
    path: Path,
    samples: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, str]],
    distances: np.ndarray,
    edges: np.ndarray,
    columns: int = 3,
) -> None:
    """Save a grid of (image, labels (P, R), mask (P, R), caption) samples as one PNG.

    The tiles are composed as one picture, so the figure has a single axes: 24 small matplotlib
    axes took longer to draw than extracting thousands of frames.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tiles = [_tile(image, labels, mask) for image, labels, mask, _ in samples]
    tile_h, tile_w = (tiles[0].shape[:2] if tiles else (64, 64))
    rows = max(1, math.ceil(len(tiles) / columns))
    caption_h = 14
    cell_h, cell_w = tile_h + caption_h + _GAP, tile_w + _GAP
    mosaic = np.full((rows * cell_h, min(columns, max(len(tiles), 1)) * cell_w, 3), 255, dtype=np.uint8)
    for i, tile in enumerate(tiles):
        top, left = (i // columns) * cell_h + caption_h, (i % columns) * cell_w
        mosaic[top:top + tile_h, left:left + tile_w] = tile

    header_px = 46
    fig = Figure(figsize=(mosaic.shape[1] / 100, (mosaic.shape[0] + header_px) / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, mosaic.shape[0] / (mosaic.shape[0] + header_px)))
    ax.imshow(mosaic, interpolation="nearest")
    ax.axis("off")
    for i, (_, _, _, caption) in enumerate(samples):
        ax.text((i % columns) * cell_w, (i // columns) * cell_h + caption_h - 3, caption, fontsize=7)
    span = math.degrees(edges[0] - edges[-1])
    legend = (f"extract preview: each frame beside its labels. Grid rows: distances {distances[0]:.1f} m "
              f"(bottom) to {distances[-1]:.1f} m (top); columns: {len(edges) - 1} ranges over "
              f"{span:.0f} deg, leftmost first.\nred = obstacle within the threshold, white = free, "
              "hatched grey = unknown (odometry found no sample there).")
    fig.text(0.01, 0.99, legend, fontsize=7, va="top")
    save_figure(fig, path)
