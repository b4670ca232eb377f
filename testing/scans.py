"""Hand-made laser scans for the controller and oracle tests: beams that hit given points."""

from __future__ import annotations

import math

import numpy as np

from sim.types import LaserScanData


def scan_of(points: list[tuple[float, float]]) -> LaserScanData:
    """A 666-beam 220 deg scan whose beams hit the nearest of the given points (within a beam)."""
    angles = np.linspace(-math.radians(110), math.radians(110), 666)
    ranges = np.full(666, np.inf, np.float32)
    for x, y in points:
        beam = int(np.argmin(np.abs(angles - math.atan2(y, x))))
        ranges[beam] = min(ranges[beam], math.hypot(x, y))
    return LaserScanData(0.0, float(angles[0]), float(angles[1] - angles[0]), 0.05, 10.0, ranges)
