"""Obstacle shapes: what to place (`ObstacleSpec`), what was placed (`Obstacle`), their exact 2D
footprints (convex polygons and circles, the shapes' cross-section at every height up to the robot's)
and the seeded random draw of one obstacle per world family.

Footprints answer the free-space and collision queries without PyBullet, which keeps them exact and fast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim import textures
from sim.params import WorldSpec

Rgba = tuple[float, float, float, float]
SHAPES = ("box", "cylinder", "wall", "brick_wall", "prism", "plus", "ell", "tiered")


@dataclass(frozen=True)
class ObstacleSpec:
    """One obstacle to place. `size`: box/wall/brick_wall/plus/ell (length, width); cylinder/tiered
    (radius,); prism (radius, sides). `texture` is a PNG path or None for plain `rgba`."""

    shape: str
    x: float
    y: float
    size: tuple[float, ...]
    height: float = 1.0
    yaw: float = 0.0
    rgba: Rgba = (0.8, 0.2, 0.2, 1.0)
    texture: str | None = None


@dataclass(frozen=True)
class Obstacle:
    """A placed obstacle: centre, bounding footprint radius (m) and its PyBullet body."""

    spec: ObstacleSpec
    radius: float
    body_id: int

    @property
    def x(self) -> float:
        return self.spec.x

    @property
    def y(self) -> float:
        return self.spec.y

    @property
    def shape(self) -> str:
        return self.spec.shape


@dataclass
class Footprints:
    """Convex polygons (counter-clockwise) and circles, flattened to arrays for vectorized queries."""

    polygons: list[np.ndarray] = field(default_factory=list)
    circles: list[tuple[float, float, float]] = field(default_factory=list)
    _cache: tuple[np.ndarray, ...] | None = None

    def add(self, polygons: list[np.ndarray], circles: list[tuple[float, float, float]]) -> None:
        self.polygons.extend(polygons)
        self.circles.extend(circles)
        self._cache = None

    def _arrays(self) -> tuple[np.ndarray, ...]:
        if self._cache is None:
            a = np.concatenate(self.polygons) if self.polygons else np.zeros((0, 2))
            b = np.concatenate([np.roll(q, -1, axis=0) for q in self.polygons]) if self.polygons else a
            starts = np.cumsum([0] + [len(q) for q in self.polygons[:-1]])
            circles = np.asarray(self.circles, dtype=np.float64).reshape(-1, 3)
            self._cache = (a, b - a, starts, circles)
        return self._cache

    def clearance(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest footprint boundary; negative inside one."""
        a, ab, starts, circles = self._arrays()
        best = math.inf
        if len(circles):
            best = float((np.hypot(circles[:, 0] - x, circles[:, 1] - y) - circles[:, 2]).min())
        if len(a):
            ap = np.array([x, y]) - a
            t = np.clip((ap * ab).sum(1) / (ab * ab).sum(1), 0.0, 1.0)
            dist = float(np.hypot(*(ap - t[:, None] * ab).T).min())
            inside = np.logical_and.reduceat(ab[:, 0] * ap[:, 1] - ab[:, 1] * ap[:, 0] >= 0.0, starts)
            best = min(best, -dist if inside.any() else dist)
        return best


def rectangle(length: float, width: float, cx: float = 0.0, cy: float = 0.0) -> np.ndarray:
    """The axis-aligned rectangle centred at (cx, cy), corners counter-clockwise."""
    hx, hy = length / 2, width / 2
    return np.array([[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy], [cx - hx, cy + hy]])


def regular_polygon(radius: float, sides: int) -> np.ndarray:
    """The regular n-gon of circumradius `radius` around the origin, a vertex on +x."""
    a = np.arange(sides) * 2 * math.pi / sides
    return radius * np.stack([np.cos(a), np.sin(a)], 1)


def local_footprint(spec: ObstacleSpec) -> tuple[list[np.ndarray], list[tuple[float, float, float]]]:
    """The shape's footprint in its own frame: (polygons, circles)."""
    if spec.shape in ("box", "wall", "brick_wall"):
        return [rectangle(spec.size[0], spec.size[1])], []
    if spec.shape in ("cylinder", "tiered"):
        return [], [(0.0, 0.0, spec.size[0])]
    if spec.shape == "prism":
        return [regular_polygon(spec.size[0], int(spec.size[1]))], []
    length, width = spec.size
    if spec.shape == "plus":
        return [rectangle(length, width), rectangle(width, length)], []
    if spec.shape == "ell":
        return [rectangle(length, width, 0.0, -(length - width) / 2),
                rectangle(width, length, -(length - width) / 2, 0.0)], []
    raise ValueError(f"unknown obstacle shape {spec.shape!r}; known: {SHAPES}")


def placed_footprint(spec: ObstacleSpec) -> tuple[list[np.ndarray], list[tuple[float, float, float]]]:
    """`local_footprint` turned by yaw and moved to (x, y)."""
    polygons, circles = local_footprint(spec)
    c, s = math.cos(spec.yaw), math.sin(spec.yaw)
    rot = np.array([[c, s], [-s, c]])
    moved = [q @ rot + (spec.x, spec.y) for q in polygons]
    return moved, [(spec.x + c * cx - s * cy, spec.y + s * cx + c * cy, r) for cx, cy, r in circles]


def opaque(rgb: tuple[float, float, float]) -> Rgba:
    """`rgb` with full alpha."""
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0)


def random_obstacle(family: str, rng: np.random.Generator, spec: WorldSpec,
                    x: float, y: float) -> ObstacleSpec:
    """One random obstacle of the family's shape set, look drawn from the family's palette."""
    unknown = family == "unknown"
    shapes = {"sparse": ("box", "cylinder"),
              "dense": ("box", "cylinder", "box", "cylinder", "wall", "brick_wall"),
              "unknown": ("prism", "plus", "ell", "tiered")}[family]
    shape = str(shapes[int(rng.integers(len(shapes)))])
    yaw = float(rng.uniform(-math.pi, math.pi))
    height = float(rng.uniform(0.6, 1.4))  # >= 0.6 m: in view at safe_d (camera sees 0.25-0.91 m up)
    size: tuple[float, ...]
    if shape == "box":
        size = (float(rng.uniform(0.3, 1.0)), float(rng.uniform(0.3, 1.0)))
    elif shape in ("cylinder", "tiered"):
        size = (float(rng.uniform(0.15, 0.5)),)
    elif shape == "wall":
        size = (float(rng.uniform(1.5, 3.5)), float(rng.uniform(0.12, 0.2)))
        height = float(rng.uniform(1.0, 1.3))
    elif shape == "brick_wall":
        size, height = (float(rng.uniform(2.0, 4.0)), 0.25), float(rng.uniform(0.9, 1.3))
    elif shape == "prism":
        size = (float(rng.uniform(0.25, 0.5)), float(rng.choice([3, 5, 6])))
    else:  # plus, ell
        size = (float(rng.uniform(0.6, 1.2)), float(rng.uniform(0.15, 0.3)))
    color = textures.random_color(rng, unknown)
    texture = None
    if not spec.randomize.obstacles:
        color = {"box": (0.7, 0.2, 0.2), "cylinder": (0.2, 0.3, 0.7), "wall": (0.6, 0.6, 0.6),
                 "brick_wall": (0.6, 0.3, 0.2)}.get(shape, (0.6, 0.2, 0.6))
    if shape == "brick_wall":
        texture = str(textures.write_png(textures.brick(rng, color, (0.8, 0.8, 0.75))))
    elif spec.randomize.obstacles and shape in ("box", "cylinder", "wall", "prism") and rng.random() < 0.5:
        patterns = textures.OBSTACLE_PATTERNS[unknown]
        pattern = patterns[int(rng.integers(len(patterns)))]
        texture = str(textures.write_png(pattern(rng, color, textures.random_color(rng, unknown))))
    return ObstacleSpec(shape, x, y, size, height, yaw, opaque(color), texture)
