"""Labels from laser and odometry (thesis 4.2.1-4.2.3, eq. 9), pure numpy, on the grid of `sim.grid`
(distances d_k, angular ranges, their conventions): a per-scan obstacle table (with the laser readings
of REP 117: -inf an obstacle closer than range_min, +inf no return, NaN invalid) and the matching of each
anchor (camera frame) to the later sample (scan) that lies d_k ahead of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from omegaconf import DictConfig

from pipeline.runtime.config import build_settings
from pipeline.runtime.errors import ConfigError
from sim.geometry import wrap_angle
from sim.grid import LabelGrid, beam_columns


@dataclass(frozen=True)
class GridParams:
    """The `grid` group: P distances up to D (`spacing` of eq. 8), R ranges over `span_deg`, the threshold."""

    distance: float
    positions: int
    spacing: str
    ranges: int
    span_deg: float
    threshold: float


def grid_from_cfg(cfg: DictConfig) -> LabelGrid:
    """The label grid of the `grid` group: what extract labels, and what the patrols' laser driver sees."""
    grid = build_settings(GridParams, cfg.grid, "grid")
    if grid.ranges < 1:
        raise ConfigError(f"grid.ranges must be at least 1, got {grid.ranges}")
    try:
        return LabelGrid.from_settings(grid.distance, grid.positions, grid.spacing,
                                       math.radians(grid.span_deg), grid.ranges, grid.threshold)
    except ValueError as exc:
        raise ConfigError(f"grid: {exc}") from exc


@dataclass(frozen=True)
class Tolerances:
    """How far a sample may be from the ideal place d_k straight ahead and still label it."""

    forward: float  # m, |dx - d_k|
    lateral: float  # m, |dy|
    heading: float  # rad, |dtheta|

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.forward, self.lateral, self.heading)


INVALID_KINDS = ("nan", "below_min", "above_max")  # REP 117 readings that say nothing about the range


@dataclass(frozen=True)
class ObstacleTable:
    """Per scan and range (cell), eq. 9 with the readings of REP 117; see `obstacle_table`."""

    obstacle: np.ndarray  # (n_scans, R) uint8: 1 where a beam of the range sees an obstacle
    known: np.ndarray  # (n_scans, R) bool: an obstacle, or enough valid beams to call the range free
    beams: int  # beams within the span, over all scans
    invalid: dict[str, int]  # of those, the invalid ones by kind (INVALID_KINDS)


def classify_beams(ranges: np.ndarray, threshold: float, range_min: float, range_max: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(obstacle, free) bool arrays shaped like `ranges`, per REP 117.

    Obstacle: `-inf` (closer than range_min) or a reading in [range_min, threshold]. Free: `+inf` (no
    return out to range_max) or a reading in [range_min, range_max] beyond the threshold. Neither
    (invalid): NaN, and finite readings below range_min (drivers' 0.0 "no reading") or above range_max.
    """
    in_range = (ranges >= range_min) & (ranges <= range_max)  # NaN and inf compare False or fail here
    obstacle = np.isneginf(ranges) | (in_range & (ranges <= threshold))
    free = np.isposinf(ranges) | (in_range & (ranges > threshold))
    return obstacle, free


def invalid_beams(ranges: np.ndarray, range_min: float, range_max: float) -> dict[str, int]:
    """How many readings of `ranges` are invalid, by kind (INVALID_KINDS)."""
    finite = np.isfinite(ranges)
    return {"nan": int(np.isnan(ranges).sum()),
            "below_min": int((finite & (ranges < range_min)).sum()),
            "above_max": int((finite & (ranges > range_max)).sum())}


def obstacle_table(
    ranges: np.ndarray,
    beam_angles: np.ndarray,
    edges: np.ndarray,
    threshold: float,
    range_min: float,
    range_max: float,
    min_valid_fraction: float,
) -> ObstacleTable:
    """Eq. 9 per scan and range with the beams classified by `classify_beams`: a range is an obstacle
    (1) when any beam of it sees one, free (0) when none does and at least `min_valid_fraction` of its
    beams (and at least one) are valid, unknown otherwise: a dead or blinded laser is no evidence of
    free space. Ranges count from the laser, whose offset from the base origin (a few cm) is neglected.
    """
    columns = beam_columns(beam_angles, edges)
    membership = (columns[:, None] == np.arange(len(edges) - 1)[None, :]).astype(np.float32)
    obstacle, free = classify_beams(ranges, threshold, range_min, range_max)
    # float32 sums of 0/1 over at most a few thousand beams are exact.
    hits = obstacle.astype(np.float32) @ membership
    valid = (obstacle | free).astype(np.float32) @ membership
    per_range = membership.sum(axis=0)
    known = (hits > 0) | ((valid >= min_valid_fraction * per_range) & (valid > 0))
    return ObstacleTable(obstacle=(hits > 0).astype(np.uint8), known=known,
                         beams=int(ranges.shape[0] * (columns >= 0).sum()),
                         invalid=invalid_beams(ranges[:, columns >= 0], range_min, range_max))


def forward_progress(pose: np.ndarray) -> np.ndarray:
    """Cumulative signed distance travelled along the robot's own heading, per odometry row.

    Reversing makes it decrease; `match_distances` copes with that.
    """
    if len(pose) == 0:
        return np.zeros(0)
    step = np.diff(pose[:, :2], axis=0)
    heading = pose[:-1, 2] + wrap_angle(np.diff(pose[:, 2])) / 2  # mid-step heading
    forward = np.cos(heading) * step[:, 0] + np.sin(heading) * step[:, 1]
    return np.concatenate([[0.0], np.cumsum(forward)])


def relative_pose(origin: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dx (ahead), dy (left), dtheta of `target` poses (..., 3) in the frames of `origin` (..., 3)."""
    cos, sin = np.cos(origin[..., 2]), np.sin(origin[..., 2])
    world_dx = target[..., 0] - origin[..., 0]
    world_dy = target[..., 1] - origin[..., 1]
    dx = cos * world_dx + sin * world_dy
    dy = -sin * world_dx + cos * world_dy
    return dx, dy, wrap_angle(target[..., 2] - origin[..., 2])


def match_distances(
    anchor_pose: np.ndarray,
    anchor_progress: np.ndarray,
    first_sample: np.ndarray,
    sample_pose: np.ndarray,
    sample_progress: np.ndarray,
    distances: np.ndarray,
    tolerances: Tolerances,
) -> tuple[np.ndarray, np.ndarray]:
    """For each anchor i and distance d_k, the sample (at or after `first_sample[i]`) whose forward
    progress beyond the anchor is closest to d_k, and whether it really lies d_k ahead in the anchor's
    frame within the tolerances. Returns (index (N, P) into the samples, valid (N, P) bool).

    Real odometry jitters and reverses, so progress is not sorted. The search runs on its suffix
    minimum (the least progress from each sample on), which is sorted and, unlike a running maximum,
    never goes stale after the robot backs up; the pick is then the closer of the two neighbours by
    actual progress, and the tolerance check on the actual relative pose rejects bad picks.
    """
    n, p, m = len(anchor_pose), len(distances), len(sample_pose)
    if m == 0 or n == 0:
        return np.zeros((n, p), dtype=np.int64), np.zeros((n, p), dtype=bool)
    floor = np.minimum.accumulate(sample_progress[::-1])[::-1]
    target = anchor_progress[:, None] + distances[None, :]
    first = first_sample[:, None]
    upper = np.clip(np.searchsorted(floor, target, side="left"), first, m - 1)
    lower = np.clip(upper - 1, first, m - 1)
    closer_below = np.abs(sample_progress[lower] - target) <= np.abs(sample_progress[upper] - target)
    index = np.where(closer_below, lower, upper)

    dx, dy, dtheta = relative_pose(anchor_pose[:, None, :], sample_pose[index])
    valid = ((np.abs(dx - distances[None, :]) <= tolerances.forward)
             & (np.abs(dy) <= tolerances.lateral)
             & (np.abs(dtheta) <= tolerances.heading)
             & (first < m))
    return index, valid


def within_recording(anchor_progress: np.ndarray, first_sample: np.ndarray, sample_progress: np.ndarray,
                     distances: np.ndarray, forward_tolerance: float) -> np.ndarray:
    """(N, P) bool: the recording goes on for at least d_k past anchor i (within the forward tolerance).

    An unknown label outside this set is structural (the run ended at P_g before d_k), not a
    failure of the odometry to place the sample; monitoring tells the two apart.
    """
    n, m = len(anchor_progress), len(sample_progress)
    if m == 0 or n == 0:
        return np.zeros((n, len(distances)), dtype=bool)
    ceiling = np.maximum.accumulate(sample_progress[::-1])[::-1]  # most progress from each sample on
    furthest = ceiling[np.clip(first_sample, 0, m - 1)] - anchor_progress
    return (furthest[:, None] >= distances[None, :] - forward_tolerance) & (first_sample < m)[:, None]


def gather_labels(obstacle: np.ndarray, known: np.ndarray, index: np.ndarray, valid: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """labels (N, P, R) uint8 from the per-sample obstacle table, 0 where unknown; mask (N, P, R) bool:
    the sample was placed (`valid`, from `match_distances`) and its range is known (`ObstacleTable`)."""
    mask = valid[:, :, None] & known[index]
    labels = np.where(mask, obstacle[index], 0).astype(np.uint8)
    return labels, mask
