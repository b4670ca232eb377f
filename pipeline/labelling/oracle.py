"""The laser oracle: the (P, R) obstacle grid the labels would give, approximated from the current
scan by geometry (future scans do not exist while driving). The camera's upper bound in `drive`, and
the driver of the patrol recordings in `acquire`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.control.controllers import make_controller
from sim.control.motion import Controller
from sim.geometry import beam_points
from sim.grid import LabelGrid
from sim.params import RobotParams
from sim.types import LaserScanData


@dataclass(frozen=True)
class GridGeometry:
    """The label grid the model predicts and the oracle computes, with the robot it is seen from."""

    grid: LabelGrid
    robot_radius: float
    mount_yaw: float

    def laser(self, scan: LaserScanData) -> np.ndarray:
        """The oracle's grid of one scan."""
        return laser_grid(scan, self.grid, self.robot_radius, self.mount_yaw)

    def controller(self, params: Mapping[str, Any], robot: RobotParams) -> Controller:
        """The controller named by `params` (a `controller` config group), reading grids of this shape."""
        half_fov = math.radians(robot.camera.hfov_deg) / 2
        return make_controller(params, robot.max_linear, robot.max_angular, half_fov, self.grid)


def laser_grid(scan: LaserScanData, grid: LabelGrid, robot_radius: float, mount_yaw: float = 0.0
               ) -> np.ndarray:
    """cells[k, r] = 1 when, seen from `grid.distances[k]` straight ahead, a valid return lies within
    `grid.threshold` in range r: eq. 9 applied at a virtual pose instead of a later scan.

    A virtual pose that a return blocks the straight way to is all ones: the scan shows only the
    obstacle's front, but the robot would be in or against it there, as in the last labels of a run.
    """
    x, y = beam_points(scan.ranges, scan.angles() + mount_yaw, scan.range_min, scan.range_max)
    distances = grid.distances
    dx = x[None, :] - distances[:, None]                      # (P, N) from each virtual pose
    dy = np.broadcast_to(y[None, :], dx.shape)
    columns = np.where(np.hypot(dx, dy) <= grid.threshold, grid.columns(np.arctan2(dy, dx)), -1)
    cells = np.zeros((len(distances), grid.ranges), dtype=bool)
    position, beam = np.nonzero(columns >= 0)
    cells[position, columns[position, beam]] = True  # a scatter: the (P, N, R) comparison took half the time
    in_corridor = (np.abs(y) < robot_radius) & (x > 0)
    first_block = x[in_corridor].min(initial=np.inf) - robot_radius
    cells[distances >= first_block] = True
    return cells.astype(np.float32)
