"""Seeded arenas for the families sparse / dense / unknown / novel: floor, walls, light and obstacles in
PyBullet, with the free-space queries on their exact footprints (`sim.obstacles`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from sim import textures
from sim.bodies import collision_mesh, create_body
from sim.bullet import p
from sim.obstacles import (
    Footprints,
    Obstacle,
    ObstacleSpec,
    Rgba,
    opaque,
    placed_footprint,
    random_obstacle,
    rectangle,
)
from sim.params import FAMILIES, WorldSpec

WALL_THICKNESS = 0.2
RASTER_RES = 0.05  # m per cell of the placement raster
PLACE_TRIES = 60  # candidates per obstacle before it is dropped (deterministic either way)


@dataclass(frozen=True)
class Light:
    """TinyRenderer lighting, drawn per world."""

    direction: tuple[float, float, float] = (0.4, 0.3, 1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.4
    specular: float = 0.05
    shadow: bool = True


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
        return [rectangle(s + 2 * t, t, 0.0, -half), rectangle(s + 2 * t, t, 0.0, half),
                rectangle(t, s + 2 * t, -half, 0.0), rectangle(t, s + 2 * t, half, 0.0)]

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
        obstacle = Obstacle(spec, radius, create_body(self.client, spec))
        self.obstacles.append(obstacle)
        self.footprints.add(polygons, circles)
        self._free[self._mask(spec)] = 0
        self._distance = None
        return obstacle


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
    palette, kw = textures.PALETTES[spec.family], {"physicsClientId": client}
    half = spec.arena_size / 2 + WALL_THICKNESS
    tiles = 2 * half / float(rng.uniform(1.0, 2.0))
    mesh = {"vertices": [[-half, -half, 0.0], [half, -half, 0.0], [half, half, 0.0], [-half, half, 0.0]],
            "indices": [0, 1, 2, 0, 2, 3], "normals": [[0.0, 0.0, 1.0]] * 4,
            "uvs": [[0.0, 0.0], [tiles, 0.0], [tiles, tiles], [0.0, tiles]]}
    if spec.randomize.floor:
        patterns = palette.floor_patterns
        pattern = patterns[int(rng.integers(len(patterns)))]
        img = pattern(rng, textures.random_color(rng, palette), textures.random_color(rng, palette))
        rgba: Rgba = (1.0, 1.0, 1.0, 1.0)
    else:
        img, rgba = textures.tiles(rng, (0.55, 0.55, 0.55), (0.4, 0.4, 0.4)), (1.0, 1.0, 1.0, 1.0)
    body = p.createMultiBody(0.0, -1, p.createVisualShape(p.GEOM_MESH, rgbaColor=rgba, **mesh, **kw), **kw)
    p.changeVisualShape(body, -1, textureUniqueId=p.loadTexture(str(textures.write_png(img)), **kw), **kw)


def _add_walls(world: World, rng: np.random.Generator) -> None:
    """The arena's four walls: bodies with collision shapes so the laser sees them."""
    spec, kw = world.spec, {"physicsClientId": world.client}
    palette = textures.PALETTES[spec.family]
    color = textures.random_color(rng, palette) if spec.randomize.walls else (0.85, 0.85, 0.8)
    texture = None
    if spec.randomize.walls:  # horizontal bands survive the box's stretched UVs along a 14 m wall
        texture = p.loadTexture(str(textures.write_png(
            textures.hstripes(rng, color, textures.random_color(rng, palette)))), **kw)
    for q in world._wall_polygons():
        lo, hi = q.min(0), q.max(0)
        ext = [*((hi - lo) / 2), spec.wall_height / 2]
        centre = [*((hi + lo) / 2), spec.wall_height / 2]
        col = collision_mesh(world.client, [q - centre[:2]], spec.wall_height)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=ext, rgbaColor=opaque(color),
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
