"""The laser oracle: the (P, R) obstacle grid the labels would give, approximated from the current
scan by geometry (future scans do not exist while driving). The camera's upper bound in `drive`, and
the driver of the patrol recordings in `acquire`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.labelling.labels import beam_columns
from sim.control.controllers import Controller, make_controller
from sim.control.occupancy import GridLayout
from sim.params import RobotParams
from sim.types import LaserScanData


@dataclass(frozen=True)
class GridGeometry:
    """The label grid the model predicts and the oracle computes: d_k, range edges, eq. 9 threshold."""

    distances: np.ndarray
    range_edges: np.ndarray
    threshold: float
    robot_radius: float
    mount_yaw: float

    def laser(self, scan: LaserScanData) -> np.ndarray:
        """The oracle's grid of one scan."""
        return laser_grid(scan, self.distances, self.range_edges, self.threshold, self.robot_radius,
                          self.mount_yaw)

    def controller(self, params: Mapping[str, Any], robot: RobotParams) -> Controller:
        """The controller named by `params` (a `controller` config group), reading grids of this shape."""
        layout = GridLayout.from_edges(self.distances, self.range_edges, self.threshold)
        half_fov = math.radians(robot.camera.hfov_deg) / 2
        return make_controller(params, robot.max_linear, robot.max_angular, half_fov, layout)


def scan_points(scan: LaserScanData, mount_yaw: float = 0.0) -> np.ndarray:
    """Valid beam returns as (N, 2) points in the base frame (x ahead, y left)."""
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    angles = scan.angles() + mount_yaw
    valid = np.isfinite(ranges) & (ranges >= scan.range_min) & (ranges <= scan.range_max)
    return np.stack([ranges[valid] * np.cos(angles[valid]), ranges[valid] * np.sin(angles[valid])], axis=1)


def laser_grid(scan: LaserScanData, distances: np.ndarray, range_edges: np.ndarray, threshold: float,
               robot_radius: float, mount_yaw: float = 0.0) -> np.ndarray:
    """grid[k, r] = 1 when, seen from `distances[k]` straight ahead, a return lies within `threshold`
    in range r: eq. 9 applied at a virtual pose instead of a later scan.

    A virtual pose that a return blocks the straight way to is all ones: the scan shows only the
    obstacle's front, but the robot would be in or against it there, as in the last labels of a run.
    """
    points = scan_points(scan, mount_yaw)
    distances = np.asarray(distances, dtype=np.float64)
    dx = points[None, :, 0] - distances[:, None]                      # (P, N) from each virtual pose
    dy = np.broadcast_to(points[None, :, 1], dx.shape)
    columns = np.where(np.hypot(dx, dy) <= threshold, beam_columns(np.arctan2(dy, dx), range_edges), -1)
    grid = (columns[..., None] == np.arange(len(range_edges) - 1)).any(axis=1)
    in_corridor = (np.abs(points[:, 1]) < robot_radius) & (points[:, 0] > 0)
    first_block = points[in_corridor, 0].min(initial=np.inf) - robot_radius
    grid[distances >= first_block] = True
    return grid.astype(np.float32)
