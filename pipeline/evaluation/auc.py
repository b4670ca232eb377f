"""ROC AUC per (distance, range) cell over known labels, and bootstrap intervals of its means over
frames or over groups of frames (worlds) (thesis 4.4.1). A cell with one class or no known label has
no AUC: NaN, never 0.5."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np


@dataclass
class CellAUC:
    """AUC (P, R) with NaN where undefined, and the known positive / negative counts behind each cell."""

    auc: np.ndarray
    n_pos: np.ndarray
    n_neg: np.ndarray

    @property
    def nan_cells(self) -> list[tuple[int, int]]:
        return [(int(p), int(r)) for p, r in np.argwhere(np.isnan(self.auc))]


def cell_auc(scores: np.ndarray, labels: np.ndarray, mask: np.ndarray) -> CellAUC:
    """roc_auc_score's value per cell of (N, P, R) scores over the frames whose label is known: `weighted_auc`
    with unit weights, which skips sklearn's input checks (0.15 s against 0.42 s for 18k frames, paid after
    every training epoch)."""
    _, positions, ranges = scores.shape
    auc = np.full((positions, ranges), np.nan)
    known_pos = (mask & (labels == 1)).sum(axis=0)
    known_neg = (mask & (labels == 0)).sum(axis=0)
    for p, r in zip(*np.nonzero((known_pos > 0) & (known_neg > 0)), strict=True):
        known = mask[:, p, r]
        unit = np.ones((1, int(known.sum())))
        auc[p, r] = weighted_auc(scores[known, p, r], labels[known, p, r] == 1, unit)[0]
    return CellAUC(auc=auc, n_pos=known_pos, n_neg=known_neg)


def near_miss_negatives(labels: np.ndarray, mask: np.ndarray, rows_ahead: int) -> np.ndarray:
    """(N, P, R) bool: the known negatives whose range holds a known positive within `rows_ahead` rows
    farther on. The obstacle lies just beyond such a cell, so telling it free is a judgement of depth, the
    camera's hardest; their share of a row's negatives grows with distance and falls again in the last
    rows, where few cells lie beyond."""
    positive = mask & (labels == 1)
    beyond = np.zeros_like(positive)
    for k in range(1, rows_ahead + 1):
        beyond[:, :-k] |= positive[:, k:]
    return mask & (labels == 0) & beyond


def row_auc_by_negatives(scores: np.ndarray, labels: np.ndarray, mask: np.ndarray, rows_ahead: int
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Per distance (P,), the mean over ranges of the cell AUC of the positives against the near-miss
    negatives alone (`near_miss_negatives`), and against the other negatives alone: a row's AUC mixes
    the two, in shares that differ from row to row."""
    near = near_miss_negatives(labels, mask, rows_ahead)
    positive = mask & (labels == 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a row with no cell of both classes stays NaN
        return (np.nanmean(cell_auc(scores, labels, positive | near).auc, axis=1),
                np.nanmean(cell_auc(scores, labels, mask & ~near).auc, axis=1))


def weighted_auc(scores: np.ndarray, positive: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """AUC of one cell under B weightings of its n frames at once (Mann-Whitney with tied scores
    counting half): scores (n,), positive (n,) bool, weights (B, n) -> (B,), NaN where a class is empty.

    With unit weights this is roc_auc_score; with bootstrap counts it is the AUC of the resample. A NaN
    score (a diverged network) gives NaN: it has no place in the ranking.
    """
    if np.isnan(scores).any():
        return np.full(len(weights), np.nan)
    order = np.argsort(scores, kind="stable")
    sorted_scores, pos = scores[order], positive[order]
    w = weights[:, order].astype(np.float64)
    tie_starts = np.flatnonzero(np.r_[True, sorted_scores[1:] != sorted_scores[:-1]])
    w_pos = np.add.reduceat(w * pos, tie_starts, axis=1)
    w_neg = np.add.reduceat(w * ~pos, tie_starts, axis=1)
    neg_below = np.cumsum(w_neg, axis=1) - w_neg
    pairs = w_pos.sum(axis=1) * w_neg.sum(axis=1)
    wins = (w_pos * (neg_below + 0.5 * w_neg)).sum(axis=1)
    return np.divide(wins, pairs, out=np.full(len(w), np.nan), where=pairs > 0)


def resample_counts(n: int, reps: int, rng: np.random.Generator, clusters: np.ndarray | None = None
                    ) -> np.ndarray | None:
    """(reps, n) times each frame is drawn in `reps` bootstrap resamples. With `clusters` (n,) (a group
    id per frame) whole groups are drawn with replacement and a frame counts as often as its group:
    frames of one world are alike, so the world is the unit of independent evidence. None when fewer
    than two groups exist: their spread cannot be estimated."""
    if clusters is None:
        return rng.multinomial(n, np.full(n, 1.0 / n), size=reps)
    _, frame_cluster = np.unique(clusters, return_inverse=True)
    k = int(frame_cluster.max()) + 1 if n else 0
    if k < 2:
        return None
    return rng.multinomial(k, np.full(k, 1.0 / k), size=reps)[:, frame_cluster]


def bootstrap_auc(scores: np.ndarray, labels: np.ndarray, mask: np.ndarray, reps: int,
                  rng: np.random.Generator, clusters: np.ndarray | None = None) -> np.ndarray:
    """Per-cell AUC (reps, P, R) of `reps` resamples of the frames (with replacement), or of their
    groups when `clusters` gives each frame's group (`resample_counts`; all NaN with fewer than two
    groups); the same resample for every cell so that means over cells stay paired."""
    n, positions, ranges = scores.shape
    out = np.full((reps, positions, ranges), np.nan)
    counts = resample_counts(n, reps, rng, clusters)
    if counts is None:
        return out
    for p in range(positions):
        for r in range(ranges):
            known = mask[:, p, r]
            if known.any():
                out[:, p, r] = weighted_auc(scores[known, p, r], labels[known, p, r] == 1, counts[:, known])
    return out


@dataclass
class AUCSummary:
    """Means of the cell AUCs (overall, per range, per distance) with 95 % bootstrap intervals."""

    mean: float
    per_range: np.ndarray
    per_distance: np.ndarray
    mean_ci: np.ndarray
    per_range_ci: np.ndarray
    per_distance_ci: np.ndarray


def summarize(cells: CellAUC, boot: np.ndarray) -> AUCSummary:
    """nanmean over cells of the point estimates; 2.5/97.5 percentiles of the same means over resamples."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices are legitimate: they stay NaN
        return AUCSummary(
            mean=float(np.nanmean(cells.auc)),
            per_range=np.nanmean(cells.auc, axis=0),
            per_distance=np.nanmean(cells.auc, axis=1),
            mean_ci=np.nanpercentile(np.nanmean(boot, axis=(1, 2)), [2.5, 97.5]),
            per_range_ci=np.nanpercentile(np.nanmean(boot, axis=1), [2.5, 97.5], axis=0).T,
            per_distance_ci=np.nanpercentile(np.nanmean(boot, axis=2), [2.5, 97.5], axis=0).T,
        )


def mean_auc(scores: np.ndarray, labels: np.ndarray, mask: np.ndarray) -> float:
    """nanmean of the per-cell AUC; NaN when no cell has both classes."""
    auc = cell_auc(scores, labels, mask).auc
    return float(np.nanmean(auc)) if np.isfinite(auc).any() else float("nan")
