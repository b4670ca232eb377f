"""Obstacle shapes: what to place (`ObstacleSpec`), what was placed (`Obstacle`), their exact 2D
footprints (convex polygons and circles, the shapes' cross-section at every height up to the robot's)
and the seeded random draw of one obstacle per world family.

Footprints answer the free-space and collision queries without PyBullet, which keeps them exact and fast.
Every shape is widest at the floor (cones and tiers narrow upwards, a dome's cap is as wide as its
plinth, a gate's rail spans its frame, stacked boxes shrink, a compound's parts taper or not): no part
overhangs the footprint, so the footprint is what the laser sees at any height up to the shape's, and what
the robot touches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from sim import textures
from sim.params import Span, WorldSpec

Rgba = tuple[float, float, float, float]
SHAPES = ("box", "cylinder", "wall", "brick_wall", "prism", "plus", "ell", "tiered",
          "cone", "dome", "gate", "stack", "polygon", "cluster", "compound")
ROUND = ("cylinder", "tiered", "cone", "dome")  # circular footprints, size (radius, ...)
RECTANGULAR = ("box", "wall", "brick_wall", "gate", "stack")  # size (length, width)
TEXTURED = ("box", "cylinder", "wall", "prism", "cone", "dome", "gate", "stack",
            "polygon", "compound")  # patterns on half of them
CONE_TOP = (0.0, 0.5)  # a cone's top radius, share of its base: a point up to a frustum
POST_CONE_TOP = (0.5, 0.9)  # a tapering pole
DOME_PLINTH = 0.2  # least share of a dome's height below its cap: the cap's radius is at most 0.8 height
POLYGON_CORNERS = (5, 9)  # a random polygon's corners before its hull, drawn in [lo, hi)
POLYGON_INSET = (0.55, 1.0)  # each corner's distance from the centre, share of the drawn radius
CLUSTER_PARTS = (2, 4)  # cylinders in a cluster, drawn in [lo, hi)
CLUSTER_PART = 0.6  # a part's radius, share of a radius drawn from the round sizes
COMPOUND_PARTS = (2, 4)  # convex parts of a compound, drawn in [lo, hi)
COMPOUND_PART = 0.7  # a part's radius, share of a radius drawn from the round sizes
COMPOUND_STEP = (0.55, 1.0)  # a later part's height, share of the first's: a stepped silhouette
COMPOUND_TAPER = (0.4, 1.0)  # a tapering part's top, share of its base (half the parts taper)
LASER_CLEARANCE = 0.25  # m, least height of a compound's part: above both lasers (0.1, 0.19 m)


@dataclass(frozen=True)
class ShapeSet:
    """A family's shapes: standing obstacles (repeats weight the draw), posts and low obstacles."""

    standing: tuple[str, ...]
    post: tuple[str, ...]
    low: tuple[str, ...]


# Posts and low obstacles keep each family's character: its own kinds of shape, in its own look.
FAMILY_SHAPES: dict[str, ShapeSet] = {
    "sparse": ShapeSet(("box", "cylinder"), ("cylinder", "box"), ("box", "cylinder")),
    "dense": ShapeSet(("box", "cylinder", "box", "cylinder", "wall", "brick_wall"), ("cylinder", "box"),
                      ("box", "cylinder")),
    "unknown": ShapeSet(("prism", "plus", "ell", "tiered"), ("prism",), ("prism", "plus", "ell", "tiered")),
    "novel": ShapeSet(("cone", "dome", "gate", "stack"), ("cone", "dome"), ("cone", "dome", "stack")),
    # Shape randomization for training: irregular convex prisms and touching groups of cylinders, kinds
    # of neither the validation family nor the test one, beside the known boxes and cylinders.
    "assorted": ShapeSet(("polygon", "cluster", "polygon", "cluster", "box", "cylinder"), ("cylinder", "box"),
                         ("polygon", "cluster")),
    # More of it: compounds of convex parts (concave outlines, steps, sloping sides), a kind of its own.
    "composite": ShapeSet(("compound", "compound", "box", "cylinder"), ("cylinder", "box"), ("compound",)),
}


@dataclass(frozen=True)
class ObstacleSpec:
    """One obstacle to place. `size`: box/wall/brick_wall/plus/ell/gate/stack (length, width);
    cylinder/tiered/dome (radius,); cone (radius, top radius); prism (radius, sides); polygon its corners
    (x0, y0, x1, y1, ...) counter-clockwise; cluster its cylinders (x0, y0, r0, x1, y1, r1, ...);
    compound its convex parts, each (corners, top share, height, x0, y0, ...) (`compound_parts`).
    `texture` is a PNG path or None for plain `rgba`."""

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
    if spec.shape in RECTANGULAR:
        return [rectangle(spec.size[0], spec.size[1])], []
    if spec.shape in ROUND:
        return [], [(0.0, 0.0, spec.size[0])]
    if spec.shape == "prism":
        return [regular_polygon(spec.size[0], int(spec.size[1]))], []
    if spec.shape == "polygon":
        return [np.asarray(spec.size, dtype=np.float64).reshape(-1, 2)], []
    if spec.shape == "cluster":
        return [], [(float(x), float(y), float(r)) for x, y, r in np.asarray(spec.size).reshape(-1, 3)]
    if spec.shape == "compound":
        return [part.base for part in compound_parts(spec.size)], []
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


def uniform(rng: np.random.Generator, span: Span) -> float:
    """A value drawn uniformly in the range [lo, hi]."""
    return float(rng.uniform(*span))


def pick(rng: np.random.Generator, options: tuple[str, ...]) -> str:
    """One of `options`, each as likely (repeats weight it)."""
    return str(options[int(rng.integers(len(options)))])


def random_polygon(rng: np.random.Generator, radius: float) -> tuple[float, ...]:
    """A convex polygon around the origin, at most `radius` from it: corners at jittered even angles and
    random insets, then their hull (counter-clockwise), flattened."""
    lo, hi = POLYGON_CORNERS
    corners = int(rng.integers(lo, hi))
    angles = (np.arange(corners) + rng.uniform(-0.4, 0.4, corners)) * 2 * math.pi / corners
    reach = radius * rng.uniform(*POLYGON_INSET, corners)
    points = np.stack([reach * np.cos(angles), reach * np.sin(angles)], 1).astype(np.float32)
    hull = cv2.convexHull(points)[:, 0, :].astype(np.float64)
    x, y = hull[:, 0], hull[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) < 0:  # twice the signed area: clockwise
        hull = hull[::-1]
    return tuple(float(v) for v in hull.ravel())


def random_cluster(rng: np.random.Generator, round_sizes: Span) -> tuple[float, ...]:
    """Two or three cylinders, each touching an earlier one (overlapping by a tenth of the two radii, so
    the footprint is one piece), centred on their mean, flattened as (x, y, r) per cylinder."""
    lo, hi = CLUSTER_PARTS
    parts: list[tuple[float, float, float]] = []
    for _ in range(int(rng.integers(lo, hi))):
        r = CLUSTER_PART * uniform(rng, round_sizes)
        if parts:
            x0, y0, r0 = parts[int(rng.integers(len(parts)))]
            a = float(rng.uniform(-math.pi, math.pi))
            parts.append((x0 + 0.9 * (r0 + r) * math.cos(a), y0 + 0.9 * (r0 + r) * math.sin(a), r))
        else:
            parts.append((0.0, 0.0, r))
    mx, my = np.mean([(x, y) for x, y, _ in parts], axis=0)
    return tuple(float(v) for x, y, r in parts for v in (x - mx, y - my, r))


@dataclass(frozen=True)
class CompoundPart:
    """One convex part of a compound: its base (counter-clockwise, in the compound's frame), its top as a
    share of the base (scaled about the base's centroid; 1: straight sides) and its height (m)."""

    base: np.ndarray
    top: float
    height: float


def compound_parts(size: tuple[float, ...]) -> list[CompoundPart]:
    """The parts a compound's `size` encodes: per part (corners n, top share, height, x0, y0, ... x(n-1),
    y(n-1))."""
    parts, values, at = [], np.asarray(size, dtype=np.float64), 0
    while at < len(values):
        n = int(values[at])
        corners = values[at + 3:at + 3 + 2 * n].reshape(n, 2)
        parts.append(CompoundPart(corners, float(values[at + 1]), float(values[at + 2])))
        at += 3 + 2 * n
    return parts


def random_compound(rng: np.random.Generator, round_sizes: Span, height: float) -> tuple[float, ...]:
    """Two or three convex parts (random polygons) in one piece: each later part centred inside an earlier
    one, so the footprint is joined and mostly concave. The first part has the full `height`, later ones a
    step lower; half the parts taper. Shape randomization along the axes a footprint extrusion lacks: a
    concave outline, a stepped silhouette and sloping sides. Centred on the parts' mean centre."""
    lo, hi = COMPOUND_PARTS
    parts: list[tuple[np.ndarray, float, float]] = []
    for k in range(int(rng.integers(lo, hi))):
        corners = np.asarray(random_polygon(rng, COMPOUND_PART * uniform(rng, round_sizes))).reshape(-1, 2)
        if parts:
            earlier = parts[int(rng.integers(len(parts)))][0]
            centre = earlier.mean(0)
            corners = corners + centre + 0.8 * (earlier[int(rng.integers(len(earlier)))] - centre)
        top = uniform(rng, COMPOUND_TAPER) if rng.random() < 0.5 else 1.0
        step = 1.0 if k == 0 else uniform(rng, COMPOUND_STEP)
        parts.append((corners, top, max(step * height, min(height, LASER_CLEARANCE))))
    middle = np.mean([c.mean(0) for c, _, _ in parts], axis=0)
    return tuple(float(v) for c, top, h in parts for v in (len(c), top, h, *(c - middle).ravel()))


def _footprint_size(shape: str, rng: np.random.Generator, spec: WorldSpec) -> tuple[float, ...]:
    """The footprint of a standing or low obstacle of `shape`, from the world's size distributions."""
    sizes = spec.obstacles
    if shape in ("box", "stack"):
        return (uniform(rng, sizes.box), uniform(rng, sizes.box))
    if shape in ("cylinder", "tiered", "dome"):
        return (uniform(rng, sizes.round),)
    if shape == "cone":
        radius = uniform(rng, sizes.round)
        return (radius, radius * uniform(rng, CONE_TOP))
    if shape == "prism":
        return (uniform(rng, sizes.prism), float(rng.choice(sizes.prism_sides)))
    if shape in ("plus", "ell", "gate"):
        return (uniform(rng, sizes.bar.length), uniform(rng, sizes.bar.width))
    if shape == "polygon":
        return random_polygon(rng, uniform(rng, sizes.round))
    if shape == "cluster":
        return random_cluster(rng, sizes.round)
    raise ValueError(f"{shape!r} has no standing size; known: {SHAPES}")


def _post_size(shape: str, rng: np.random.Generator, spec: WorldSpec) -> tuple[float, ...]:
    """A post's footprint: `radius` is its half-width (a square box post is 2 radius wide)."""
    radius = uniform(rng, spec.obstacles.post.radius)
    if shape == "box":
        return (2 * radius, 2 * radius)
    if shape == "cone":
        return (radius, radius * uniform(rng, POST_CONE_TOP))
    if shape == "prism":
        return (radius, float(rng.choice(spec.obstacles.prism_sides)))
    if shape in ("cylinder", "dome"):
        return (radius,)
    raise ValueError(f"{shape!r} has no post size; known: {SHAPES}")


def _draw_shape(family: str, rng: np.random.Generator,
                spec: WorldSpec) -> tuple[str, float, tuple[float, ...]]:
    """(shape, height, size): a post, a low obstacle or a standing one, by the world's fractions."""
    sizes, shapes = spec.obstacles, FAMILY_SHAPES[family]
    kind = float(rng.random())
    if kind < sizes.post.fraction:
        shape = pick(rng, shapes.post)
        height = uniform(rng, sizes.height)
        size = _post_size(shape, rng, spec)
    else:
        if kind < sizes.post.fraction + sizes.low.fraction:
            shape = pick(rng, shapes.low)
            height = uniform(rng, sizes.low.height)
        else:
            shape = pick(rng, shapes.standing)
            if shape in ("wall", "brick_wall"):
                slab = sizes.wall if shape == "wall" else sizes.brick_wall
                return shape, uniform(rng, slab.height), (uniform(rng, slab.length), uniform(rng, slab.width))
            height = uniform(rng, sizes.height)  # >= 0.6 m: in view at safe_d (camera sees 0.25-0.91 m up)
        size = (random_compound(rng, sizes.round, height) if shape == "compound"
                else _footprint_size(shape, rng, spec))
    if shape == "dome":  # the cap sits on a plinth: no wider than it, and not below the floor
        size = (min(size[0], (1.0 - DOME_PLINTH) * height),)
    return shape, height, size


def random_obstacle(family: str, rng: np.random.Generator, spec: WorldSpec,
                    x: float, y: float) -> ObstacleSpec:
    """One random obstacle of the family's shape sets (`FAMILY_SHAPES`), sized by `spec.obstacles`, its
    look drawn from the family's palette."""
    shape, height, size = _draw_shape(family, rng, spec)
    yaw = float(rng.uniform(-math.pi, math.pi))
    palette = textures.PALETTES[family]
    color = textures.random_color(rng, palette)
    texture = None
    if not spec.randomize.obstacles:
        color = palette.default.get(shape, palette.other)
    if shape == "brick_wall":
        texture = str(textures.write_png(textures.brick(rng, color, (0.8, 0.8, 0.75))))
    elif spec.randomize.obstacles and shape in TEXTURED and rng.random() < 0.5:
        pattern = palette.obstacle_patterns[int(rng.integers(len(palette.obstacle_patterns)))]
        texture = str(textures.write_png(pattern(rng, color, textures.random_color(rng, palette))))
    return ObstacleSpec(shape, x, y, size, height, yaw, opaque(color), texture)
