"""The label grid of thesis 4.2.1 (eq. 8-9): P distances d_k ahead by R angular ranges, and the eq. 9
threshold. The one definition of its geometry that the labels, the dataset and model files, the laser
oracle and the controllers' occupancy map share.

Conventions: angles are counter-clockwise positive in the robot base frame (ROS), so positive is
left; column 0 is the leftmost range and `range_edges` decrease.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

SPACINGS = ("linear", "dense_near")


def label_distances(distance: float, positions: int, spacing: str = "linear") -> np.ndarray:
    """The P distances ahead, from 0 to D.

    `linear` is eq. 8, d_k = k D / (P - 1). `dense_near` is quadratic, d_k = D (k / (P - 1))^2:
    the same end points, with positions packed near the robot where the avoidance decisions are made
    and odometry drift is smallest.
    """
    if positions < 2:
        raise ValueError(f"need at least 2 positions, got {positions}")
    if spacing not in SPACINGS:
        raise ValueError(f"spacing {spacing!r} unknown; expected one of {SPACINGS}")
    fraction = np.arange(positions, dtype=np.float64) / (positions - 1)
    return distance * (fraction if spacing == "linear" else fraction**2)


def range_edges(span: float, ranges: int) -> np.ndarray:
    """R + 1 edges (rad) of R equal ranges over `span` centred ahead, from left (+span/2) to right."""
    return np.linspace(span / 2, -span / 2, ranges + 1)


def beam_columns(beam_angles: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Column (range) of each beam, -1 for beams outside the span; angles in [-pi, pi)."""
    ranges = len(edges) - 1
    width = (edges[0] - edges[-1]) / ranges
    columns = np.floor((edges[0] - beam_angles) / width).astype(np.int64)
    columns = np.minimum(columns, ranges - 1)  # the right edge itself belongs to the last range
    columns[(beam_angles > edges[0]) | (beam_angles < edges[-1])] = -1
    return columns


class GridShape:
    """The (P, R) shape from `distances` (P,) and `range_edges` (R+1,): a base for the records that
    carry both (the dataset's metadata, the model file, the export, `LabelGrid`)."""

    distances: np.ndarray
    range_edges: np.ndarray

    @property
    def positions(self) -> int:
        return len(self.distances)

    @property
    def ranges(self) -> int:
        return len(self.range_edges) - 1


@dataclass(frozen=True, eq=False)
class LabelGrid(GridShape):
    """Where the cells of a (P, R) grid lie: `distances` d_k ahead (m), `range_edges` (rad, column 0
    leftmost) and the eq. 9 `threshold` (m), the reach of a cell from its virtual pose."""

    distances: np.ndarray
    range_edges: np.ndarray
    threshold: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "distances", np.asarray(self.distances, dtype=np.float64))
        object.__setattr__(self, "range_edges", np.asarray(self.range_edges, dtype=np.float64))
        object.__setattr__(self, "threshold", float(self.threshold))

    @classmethod
    def from_settings(cls, distance: float, positions: int, spacing: str, span: float, ranges: int,
                      threshold: float) -> LabelGrid:
        """Eq. 8's distances (`label_distances`) and R equal ranges over `span` rad (`range_edges`)."""
        return cls(label_distances(distance, positions, spacing), range_edges(span, ranges), threshold)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> LabelGrid:
        """The inverse of `as_dict`."""
        return cls(np.array(values["distances"]), np.array(values["range_edges"]), float(values["threshold"]))

    def as_dict(self) -> dict[str, Any]:
        """Plain values (lists and a float), for configs, hashes and pickles."""
        return {"distances": self.distances.tolist(), "range_edges": self.range_edges.tolist(),
                "threshold": self.threshold}

    @property
    def bearings(self) -> np.ndarray:
        """(R,) each range's centre (rad, left positive)."""
        return (self.range_edges[:-1] + self.range_edges[1:]) / 2

    def columns(self, beam_angles: np.ndarray) -> np.ndarray:
        """`beam_columns` on this grid's ranges."""
        return beam_columns(beam_angles, self.range_edges)

    def tips(self) -> tuple[np.ndarray, np.ndarray]:
        """(P, R) robot-frame x and y of each cell's sector tip: d_k ahead, then `threshold` along the
        range's bearing."""
        x = self.distances[:, None] + self.threshold * np.cos(self.bearings)[None, :]
        y = np.broadcast_to(self.threshold * np.sin(self.bearings)[None, :], x.shape)
        return x, y
