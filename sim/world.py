"""Seeded arenas for the families sparse / dense / unknown: PyBullet bodies plus exact 2D footprints.

Footprints (convex polygons and circles, the shapes' cross-section at every height up to the robot's)
answer the free-space and collision queries without PyBullet, which keeps them exact and fast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from sim import textures
from sim.bullet import p
from sim.params import FAMILIES, WorldSpec

Rgba = tuple[float, float, float, float]
WALL_THICKNESS = 0.2
RASTER_RES = 0.05  # m per cell of the placement raster
PLACE_TRIES = 60  # candidates per obstacle before it is dropped (deterministic either way)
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


@dataclass(frozen=True)
class Light:
    """TinyRenderer lighting, drawn per world."""

    direction: tuple[float, float, float] = (0.4, 0.3, 1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.4
    specular: float = 0.05
    shadow: bool = True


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


def _rect(length: float, width: float, cx: float = 0.0, cy: float = 0.0) -> np.ndarray:
    hx, hy = length / 2, width / 2
    return np.array([[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy], [cx - hx, cy + hy]])


def _ngon(radius: float, sides: int) -> np.ndarray:
    a = np.arange(sides) * 2 * math.pi / sides
    return radius * np.stack([np.cos(a), np.sin(a)], 1)


def local_footprint(spec: ObstacleSpec) -> tuple[list[np.ndarray], list[tuple[float, float, float]]]:
    """The shape's footprint in its own frame: (polygons, circles)."""
    if spec.shape in ("box", "wall", "brick_wall"):
        return [_rect(spec.size[0], spec.size[1])], []
    if spec.shape in ("cylinder", "tiered"):
        return [], [(0.0, 0.0, spec.size[0])]
    if spec.shape == "prism":
        return [_ngon(spec.size[0], int(spec.size[1]))], []
    length, width = spec.size
    if spec.shape == "plus":
        return [_rect(length, width), _rect(width, length)], []
    if spec.shape == "ell":
        return [_rect(length, width, 0.0, -(length - width) / 2),
                _rect(width, length, -(length - width) / 2, 0.0)], []
    raise ValueError(f"unknown obstacle shape {spec.shape!r}; known: {SHAPES}")


def placed_footprint(spec: ObstacleSpec) -> tuple[list[np.ndarray], list[tuple[float, float, float]]]:
    """`local_footprint` turned by yaw and moved to (x, y)."""
    polygons, circles = local_footprint(spec)
    c, s = math.cos(spec.yaw), math.sin(spec.yaw)
    rot = np.array([[c, s], [-s, c]])
    moved = [q @ rot + (spec.x, spec.y) for q in polygons]
    return moved, [(spec.x + c * cx - s * cy, spec.y + s * cx + c * cy, r) for cx, cy, r in circles]


def _prism_mesh(radius: float, sides: int, height: float) -> dict:
    """Flat-shaded n-gon prism (sides + top) with per-face normals and UVs, base at z = 0."""
    ring = _ngon(radius, sides)
    verts, normals, uvs, idx = [], [], [], []
    for k in range(sides):
        (x0, y0), (x1, y1) = ring[k], ring[(k + 1) % sides]
        n = [(y1 - y0), -(x1 - x0), 0.0]
        norm = math.hypot(n[0], n[1])
        base = len(verts)
        verts += [[x0, y0, 0.0], [x1, y1, 0.0], [x1, y1, height], [x0, y0, height]]
        normals += [[n[0] / norm, n[1] / norm, 0.0]] * 4
        uvs += [[0, 0], [1, 0], [1, 1], [0, 1]]
        idx += [base, base + 2, base + 1, base, base + 3, base + 2]
    top = len(verts)
    verts += [[x, y, height] for x, y in ring]
    normals += [[0.0, 0.0, 1.0]] * sides
    uvs += [[0.5 + x / (2 * radius), 0.5 + y / (2 * radius)] for x, y in ring]
    for k in range(1, sides - 1):
        idx += [top, top + k, top + k + 1]
    return {"vertices": verts, "indices": idx, "normals": normals, "uvs": uvs}


class World:
    """The arena of one client: bounds, obstacles, light, and free-space queries."""

    def __init__(self, client: int, spec: WorldSpec, light: Light) -> None:
        self.client = client
        self.spec = spec
        self.light = light
        half = spec.arena_size / 2
        self.bounds = (-half, half, -half, half)  # inner faces of the arena walls: xmin, xmax, ymin, ymax
        self.obstacles: list[Obstacle] = []
        self.footprints = Footprints()
        cells = round(spec.arena_size / RASTER_RES)
        self._free = np.full((cells, cells), 255, np.uint8)  # placement raster, 0 = occupied
        self._free[[0, -1], :] = 0
        self._free[:, [0, -1]] = 0
        self._distance: np.ndarray | None = None  # distance transform of _free, until the next obstacle
        for q in self._wall_polygons():
            self.footprints.add([q], [])

    def _wall_polygons(self) -> list[np.ndarray]:
        s, t = self.spec.arena_size, WALL_THICKNESS
        half = s / 2 + t / 2
        return [_rect(s + 2 * t, t, 0.0, -half), _rect(s + 2 * t, t, 0.0, half),
                _rect(t, s + 2 * t, -half, 0.0), _rect(t, s + 2 * t, half, 0.0)]

    def clearance(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest obstacle or wall surface (negative inside one)."""
        return self.footprints.clearance(x, y)

    def is_free(self, x: float, y: float, radius: float) -> bool:
        """Whether a circle of `radius` at (x, y) touches no obstacle or wall."""
        return self.clearance(x, y) > radius

    def sample_free(self, rng: np.random.Generator, radius: float, tries: int = 1000) -> tuple[float, float]:
        """A uniformly drawn centre where a circle of `radius` is free."""
        xmin, xmax, ymin, ymax = self.bounds
        for _ in range(tries):
            x, y = rng.uniform(xmin + radius, xmax - radius), rng.uniform(ymin + radius, ymax - radius)
            if self.is_free(x, y, radius):
                return float(x), float(y)
        raise RuntimeError(f"no free spot of radius {radius} m in {tries} tries")

    def _mask(self, spec: ObstacleSpec) -> np.ndarray:
        """The footprint rasterized onto the placement grid."""
        mask = np.zeros_like(self._free)
        polygons, circles = placed_footprint(spec)
        offset = self.spec.arena_size / 2 / RASTER_RES  # world origin in cells; cv2 points are (x, y)
        for q in polygons:
            cv2.fillConvexPoly(mask, np.round(q / RASTER_RES + offset).astype(np.int32), 1)
        for cx, cy, r in circles:
            centre = (round(cx / RASTER_RES + offset), round(cy / RASTER_RES + offset))
            cv2.circle(mask, centre, max(1, round(r / RASTER_RES)), 1, -1)
        return mask.astype(bool)

    def fits(self, spec: ObstacleSpec, gap: float) -> bool:
        """Whether `spec` keeps at least `gap` metres to every obstacle and wall already placed."""
        mask = self._mask(spec)
        if not mask.any():
            return False
        if self._distance is None:
            self._distance = cv2.distanceTransform(self._free, cv2.DIST_L2, 5)
        return bool(self._distance[mask].min() * RASTER_RES > gap)

    def add_obstacle(self, spec: ObstacleSpec) -> Obstacle:
        """Create the obstacle's body (no gap check: scenarios place obstacles where they want)."""
        polygons, circles = placed_footprint(spec)
        reach = [float(np.hypot(*(q - (spec.x, spec.y)).T).max()) for q in polygons]
        reach += [math.hypot(cx - spec.x, cy - spec.y) + r for cx, cy, r in circles]
        radius = max(reach)
        obstacle = Obstacle(spec, radius, _create_body(self.client, spec))
        self.obstacles.append(obstacle)
        self.footprints.add(polygons, circles)
        self._free[self._mask(spec)] = 0
        self._distance = None
        return obstacle


CIRCLE_SIDES = 32  # collision polygon of round footprints, circumscribed: the laser never sees less


def _collision_mesh(client: int, polygons: list[np.ndarray], height: float) -> int:
    """A static triangle mesh of the footprint polygons extruded from the floor to `height`.

    Triangle meshes cost the ray test ~0.02 ms per body against ~0.5 ms for a cylinder (GJK), and
    only the laser uses collision shapes: contacts are decided on the exact footprints.
    """
    verts: list[list[float]] = []
    idx: list[int] = []
    for q in polygons:
        n, base = len(q), len(verts)
        verts += [[float(x), float(y), 0.0] for x, y in q] + [[float(x), float(y), height] for x, y in q]
        for k in range(n):
            a, b = base + k, base + (k + 1) % n
            idx += [a, b, b + n, a, b + n, a + n]
        idx += [i for k in range(1, n - 1) for i in (base + n, base + n + k, base + n + k + 1)]
    return p.createCollisionShape(p.GEOM_MESH, vertices=verts, indices=idx,
                                  flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=client)


def _create_body(client: int, spec: ObstacleSpec) -> int:
    """The PyBullet body of one obstacle; static (mass 0), standing on the floor."""
    h, kw = spec.height, {"physicsClientId": client}
    polygons, circles = local_footprint(spec)
    ring = _ngon(1.0 / math.cos(math.pi / CIRCLE_SIDES), CIRCLE_SIDES)
    col = _collision_mesh(client, polygons + [ring * r + (cx, cy) for cx, cy, r in circles], h)
    if spec.shape in ("box", "wall", "brick_wall"):
        ext = [spec.size[0] / 2, spec.size[1] / 2, h / 2]
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=ext, rgbaColor=spec.rgba,
                                  visualFramePosition=(0.0, 0.0, h / 2), **kw)
    elif spec.shape == "cylinder":
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=spec.size[0], length=h, rgbaColor=spec.rgba,
                                  visualFramePosition=(0.0, 0.0, h / 2), **kw)
    elif spec.shape == "prism":
        vis = p.createVisualShape(p.GEOM_MESH, rgbaColor=spec.rgba,
                                  **_prism_mesh(spec.size[0], int(spec.size[1]), h), **kw)
    else:
        vis = _compound_visual(client, spec)
    yaw = p.getQuaternionFromEuler((0.0, 0.0, spec.yaw))
    body = p.createMultiBody(0.0, col, vis, basePosition=(spec.x, spec.y, 0.0), baseOrientation=yaw, **kw)
    if spec.texture is not None:
        texture = p.loadTexture(spec.texture, **kw)
        p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=(1, 1, 1, 1), **kw)
    return body


def _compound_visual(client: int, spec: ObstacleSpec) -> int:
    """Visual shape arrays: plus and ell (two bars), tiered (three stacked, narrowing cylinders)."""
    h, kw = spec.height, {"physicsClientId": client}
    if spec.shape == "tiered":
        r = spec.size[0]
        radii, heights = [r, 0.75 * r, 0.5 * r], [h * 0.4, h * 0.35, h * 0.25]
        z = np.cumsum([0.0, *heights[:-1]]) + np.array(heights) / 2
        shades = [(*(min(1.0, c * f) for c in spec.rgba[:3]), 1.0) for f in (1.0, 0.8, 1.2)]
        return p.createVisualShapeArray([p.GEOM_CYLINDER] * 3, radii=radii, lengths=heights,
                                        rgbaColors=shades,
                                        visualFramePositions=[[0.0, 0.0, float(zi)] for zi in z], **kw)
    polygons, _ = local_footprint(spec)
    ext, positions = [], []
    for q in polygons:
        lo, hi = q.min(0), q.max(0)
        ext.append([*((hi - lo) / 2), h / 2])
        positions.append([*((hi + lo) / 2), h / 2])
    second = (*(0.6 * c for c in spec.rgba[:3]), 1.0)  # the second bar darker: same hue band
    return p.createVisualShapeArray([p.GEOM_BOX] * len(polygons), halfExtents=ext,
                                    rgbaColors=[spec.rgba, second], visualFramePositions=positions, **kw)


def _rgba(rgb: tuple[float, float, float]) -> Rgba:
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
    return ObstacleSpec(shape, x, y, size, height, yaw, _rgba(color), texture)


def _draw_light(rng: np.random.Generator, spec: WorldSpec) -> Light:
    if not spec.randomize.light:
        return Light(shadow=spec.shadows)
    azimuth, elevation = rng.uniform(-math.pi, math.pi), rng.uniform(math.radians(30), math.radians(80))
    direction = (math.cos(azimuth) * math.cos(elevation), math.sin(azimuth) * math.cos(elevation),
                 math.sin(elevation))
    strength = float(rng.uniform(0.7, 1.0))
    ambient = float(rng.uniform(0.35, 0.7))
    return Light(direction, (strength, strength, strength), ambient, float(rng.uniform(0.3, 0.6)),
                 float(rng.uniform(0.0, 0.15)), spec.shadows)


def _add_floor(client: int, rng: np.random.Generator, spec: WorldSpec) -> None:
    """A visual-only floor quad at z = 0 with its texture tiled every 1-2 m (rays never go down)."""
    unknown, kw = spec.family == "unknown", {"physicsClientId": client}
    half = spec.arena_size / 2 + WALL_THICKNESS
    tiles = 2 * half / float(rng.uniform(1.0, 2.0))
    mesh = {"vertices": [[-half, -half, 0.0], [half, -half, 0.0], [half, half, 0.0], [-half, half, 0.0]],
            "indices": [0, 1, 2, 0, 2, 3], "normals": [[0.0, 0.0, 1.0]] * 4,
            "uvs": [[0.0, 0.0], [tiles, 0.0], [tiles, tiles], [0.0, tiles]]}
    if spec.randomize.floor:
        patterns = textures.FLOOR_PATTERNS[unknown]
        pattern = patterns[int(rng.integers(len(patterns)))]
        img = pattern(rng, textures.random_color(rng, unknown), textures.random_color(rng, unknown))
        rgba: Rgba = (1.0, 1.0, 1.0, 1.0)
    else:
        img, rgba = textures.tiles(rng, (0.55, 0.55, 0.55), (0.4, 0.4, 0.4)), (1.0, 1.0, 1.0, 1.0)
    body = p.createMultiBody(0.0, -1, p.createVisualShape(p.GEOM_MESH, rgbaColor=rgba, **mesh, **kw), **kw)
    p.changeVisualShape(body, -1, textureUniqueId=p.loadTexture(str(textures.write_png(img)), **kw), **kw)


def _add_walls(world: World, rng: np.random.Generator) -> None:
    """The arena's four walls: bodies with collision shapes so the laser sees them."""
    spec, kw = world.spec, {"physicsClientId": world.client}
    unknown = spec.family == "unknown"
    color = textures.random_color(rng, unknown) if spec.randomize.walls else (0.85, 0.85, 0.8)
    texture = None
    if spec.randomize.walls:  # horizontal bands survive the box's stretched UVs along a 14 m wall
        texture = p.loadTexture(str(textures.write_png(
            textures.hstripes(rng, color, textures.random_color(rng, unknown)))), **kw)
    for q in world._wall_polygons():
        lo, hi = q.min(0), q.max(0)
        ext = [*((hi - lo) / 2), spec.wall_height / 2]
        centre = [*((hi + lo) / 2), spec.wall_height / 2]
        col = _collision_mesh(world.client, [q - centre[:2]], spec.wall_height)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=ext, rgbaColor=_rgba(color),
                                  visualFramePosition=(0.0, 0.0, spec.wall_height / 2), **kw)
        body = p.createMultiBody(0.0, col, vis, basePosition=(*centre[:2], 0.0), **kw)
        if texture is not None:
            p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=(1, 1, 1, 1), **kw)


def build_world(client: int, spec: WorldSpec, extra_obstacles: tuple[ObstacleSpec, ...] = ()) -> World:
    """Build the seeded arena of `spec` in `client`: floor, walls, light, `extra_obstacles` first,
    then the family's random obstacles, each at least `spec.min_gap` from everything else."""
    rng = np.random.default_rng([spec.seed, FAMILIES.index(spec.family)])
    world = World(client, spec, _draw_light(rng, spec))
    _add_floor(client, rng, spec)
    _add_walls(world, rng)
    for extra in extra_obstacles:
        world.add_obstacle(extra)
    lo, hi = spec.obstacle_count
    wanted = int(rng.integers(lo, hi + 1))
    if spec.family == "dense" and wanted:  # the brick wall of thesis batches 2-3 is always there
        first = random_obstacle("dense", rng, spec, 0.0, 0.0)
        while first.shape != "brick_wall":
            first = random_obstacle("dense", rng, spec, 0.0, 0.0)
    xmin, xmax, ymin, ymax = world.bounds
    for k in range(wanted):
        candidate = (first if spec.family == "dense" and k == 0
                     else random_obstacle(spec.family, rng, spec, 0, 0))
        for _ in range(PLACE_TRIES):
            x, y = float(rng.uniform(xmin, xmax)), float(rng.uniform(ymin, ymax))
            placed = ObstacleSpec(candidate.shape, x, y, candidate.size, candidate.height, candidate.yaw,
                                  candidate.rgba, candidate.texture)
            if world.fits(placed, spec.min_gap):
                world.add_obstacle(placed)
                break
    return world
