"""Waypoint loops with obstacles on every leg (thesis Fig. 15), generated from seeds for a world family,
the obstacles drawn from that family's own shape and texture catalogue, and the seeds of the loop sets.

Each leg's straight line is blocked, so a controller that ignores its sensor cannot close the loop.
The loops of each use come from their own stream of seeds (`loop_seed`): the acquire stage's patrols
(recorded and trained on), the drive stage's validation loops (what models and controllers may be
chosen on) and its test loops (reported only), so no loop is ever in two of them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sim.obstacles import Footprints, ObstacleSpec, placed_footprint, random_obstacle
from sim.params import FAMILIES, WorldSpec
from sim.typed import build_dataclass
from sim.types import Pose2D

Point = tuple[float, float]
DRAWS = 60  # candidate obstacles per placement before the loop is redrawn (deterministic either way)
ATTEMPTS = 20  # loops drawn for one seed before giving up
RIM_ANGLES = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)  # circle footprints checked at these
# The streams of loop seeds, one per use of a loop; the fourth entry of the seed sequence.
PATROL_LOOPS = 1  # the acquire stage's patrols (as patrol seeds always were)
VALIDATION_LOOPS = 2  # the drive stage's validation loops
TEST_LOOPS = 3  # the drive stage's test loops
SMALL_LOOPS = 4  # the drive stage's loops of thin posts and low obstacles
SMALL_VALIDATION_LOOPS = 5  # the drive stage's validation loops of thin posts and low obstacles


def loop_seed(seed: int, family: str, index: int, stream: int) -> int:
    """The scenario seed of loop `index` of `family` in `stream`, for the run seed `seed`."""
    return int(np.random.SeedSequence([seed, FAMILIES.index(family), index, stream]).generate_state(1)[0])


@dataclass(frozen=True)
class LoopShape:
    """The `loop.shape` group: square side (m), how far obstacles keep from waypoints and from each other,
    distractors beside the loop per family (inclusive range; a family not named has none)."""

    side: float
    waypoint_clearance: float
    gap: float
    distractors: dict[str, tuple[int, int]]


@dataclass(frozen=True)
class LoopParams:
    """Shape of the loop and its obstacles: square side (m), how far obstacles keep from waypoints and
    from each other, distractors beside the loop per family (inclusive range)."""

    side: float
    waypoint_clearance: float
    gap: float
    distractors: tuple[int, int]
    robot_radius: float

    @classmethod
    def from_shape(cls, shape: LoopShape, family: str, robot_radius: float) -> LoopParams:
        """One family's loop of the shape."""
        return cls(shape.side, shape.waypoint_clearance, shape.gap, shape.distractors.get(family, (0, 0)),
                   robot_radius)

    @classmethod
    def from_dict(cls, cfg: Mapping[str, Any], family: str, robot_radius: float) -> LoopParams:
        """One family's loop from a `loop.shape`-shaped mapping."""
        return cls.from_shape(build_dataclass(LoopShape, cfg, where="loop.shape"), family, robot_radius)


@dataclass(frozen=True)
class Scenario:
    """A loop: the robot starts on waypoint 0 facing waypoint 1, visits 1, 2, 3 and returns to 0."""

    family: str
    seed: int
    waypoints: tuple[Point, ...]
    obstacles: tuple[ObstacleSpec, ...]

    @property
    def goals(self) -> tuple[Point, ...]:
        """The waypoints in the order they are driven to, ending where the loop started."""
        return (*self.waypoints[1:], self.waypoints[0])

    @property
    def start(self) -> Pose2D:
        (x0, y0), (x1, y1) = self.waypoints[0], self.waypoints[1]
        return Pose2D(x0, y0, math.atan2(y1 - y0, x1 - x0))

    @property
    def loop_length(self) -> float:
        """Length of the straight loop: the lower bound of any collision-free lap."""
        return sum(math.dist(a, b) for a, b in legs(self.waypoints))

    def world(self, base: WorldSpec) -> WorldSpec:
        """The world to simulate: the family's arena look seeded by the scenario, only our obstacles."""
        return replace(base, family=self.family, seed=self.seed, obstacle_count=(0, 0))


def legs(waypoints: Sequence[Point]) -> list[tuple[Point, Point]]:
    return [(waypoints[i], waypoints[(i + 1) % len(waypoints)]) for i in range(len(waypoints))]


def footprints_of(obstacles: Sequence[ObstacleSpec]) -> Footprints:
    prints = Footprints()
    for spec in obstacles:
        prints.add(*placed_footprint(spec))
    return prints


def segment_clearance(prints: Footprints, a: Point, b: Point, step: float = 0.05) -> float:
    """Smallest clearance to `prints` along the segment a-b, sampled every `step` metres."""
    n = max(2, math.ceil(math.dist(a, b) / step) + 1)
    return min(prints.clearance(float(x), float(y))
               for x, y in zip(np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n), strict=True))


def bounding_circle(spec: ObstacleSpec) -> tuple[float, float, float]:
    """Centre and radius of a circle around the obstacle's footprint: cheap, conservative checks."""
    polygons, circles = placed_footprint(spec)
    reach = [float(np.hypot(*(q - (spec.x, spec.y)).T).max()) for q in polygons]
    reach += [math.hypot(cx - spec.x, cy - spec.y) + r for cx, cy, r in circles]
    return spec.x, spec.y, max(reach)


def point_segment_distance(point: Point, a: Point, b: Point) -> float:
    (px, py), (ax, ay), (bx, by) = point, a, b
    abx, aby = bx - ax, by - ay
    t = min(1.0, max(0.0, ((px - ax) * abx + (py - ay) * aby) / (abx * abx + aby * aby)))
    return math.hypot(px - ax - t * abx, py - ay - t * aby)


def make_scenario(family: str, seed: int, base: WorldSpec, loop: LoopParams) -> Scenario:
    """The seeded loop: a square turned at random near the arena centre, one catalogue obstacle across
    each leg near its middle, distractors beside the loop that keep a passage (`gap`) to the others.

    A loop where some leg gets no fitting obstacle is redrawn from the next sub-seed."""
    if family not in FAMILIES:
        raise ValueError(f"world family {family!r} not in {FAMILIES}")
    spec = replace(base, family=family, seed=seed)
    for attempt in range(ATTEMPTS):
        rng = np.random.default_rng([seed, FAMILIES.index(family), 4515, attempt])  # 4.5: the controller
        waypoints = _square(rng, loop.side)
        placed: list[ObstacleSpec] = []
        for a, b in legs(waypoints):
            blocking = _blocking(rng, spec, a, b, waypoints, placed, loop)
            if blocking is None:
                break
            placed.append(blocking)
        else:
            lo, hi = loop.distractors
            for _ in range(int(rng.integers(lo, hi + 1))):
                distractor = _distractor(rng, spec, waypoints, placed, loop)
                if distractor is not None:
                    placed.append(distractor)
            return Scenario(family, seed, waypoints, tuple(placed))
    raise RuntimeError(f"{family} seed {seed}: no loop with an obstacle across every leg in {ATTEMPTS} draws")


def _square(rng: np.random.Generator, side: float) -> tuple[Point, ...]:
    """Four corners of a square turned at random near the arena centre, in either direction."""
    turn = rng.uniform(-math.pi, math.pi)
    centre = rng.uniform(-1.0, 1.0, 2)
    half = side / 2
    corners = [(-half, -half), (half, -half), (half, half), (-half, half)]
    waypoints = tuple((float(centre[0] + math.cos(turn) * x - math.sin(turn) * y),
                       float(centre[1] + math.sin(turn) * x + math.cos(turn) * y)) for x, y in corners)
    return waypoints[::-1] if rng.random() < 0.5 else waypoints


def _fits(candidate: ObstacleSpec, waypoints: Sequence[Point], placed: Sequence[ObstacleSpec],
          loop: LoopParams) -> bool:
    alone = footprints_of([candidate])
    if min(alone.clearance(x, y) for x, y in waypoints) < loop.waypoint_clearance:
        return False
    others = footprints_of(placed)
    polygons, circles = placed_footprint(candidate)
    rim = [tuple(v) for q in polygons for v in q] + [(cx + r * math.cos(a), cy + r * math.sin(a))
                                                     for cx, cy, r in circles for a in RIM_ANGLES]
    return not placed or min(others.clearance(float(x), float(y)) for x, y in rim) >= loop.gap


def _blocking(rng: np.random.Generator, spec: WorldSpec, a: Point, b: Point, waypoints: Sequence[Point],
              placed: Sequence[ObstacleSpec], loop: LoopParams) -> ObstacleSpec | None:
    for _ in range(DRAWS):
        t, offset = rng.uniform(0.5, 0.65), rng.uniform(-0.15, 0.15)
        length = math.dist(a, b)
        ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        x, y = a[0] + t * (b[0] - a[0]) - uy * offset, a[1] + t * (b[1] - a[1]) + ux * offset
        candidate = random_obstacle(spec.family, rng, spec, float(x), float(y))
        if _blocks(candidate, a, b, loop.robot_radius) and _fits(candidate, waypoints, placed, loop):
            return candidate
    return None


def _blocks(candidate: ObstacleSpec, a: Point, b: Point, robot_radius: float) -> bool:
    """Whether the robot driving straight from a to b would touch the obstacle."""
    cx, cy, reach = bounding_circle(candidate)
    if point_segment_distance((cx, cy), a, b) >= reach + robot_radius:
        return False
    return segment_clearance(footprints_of([candidate]), a, b) < robot_radius


def _distractor(rng: np.random.Generator, spec: WorldSpec, waypoints: Sequence[Point],
                placed: Sequence[ObstacleSpec], loop: LoopParams) -> ObstacleSpec | None:
    xs, ys = zip(*waypoints, strict=True)
    for _ in range(DRAWS):
        x, y = rng.uniform(min(xs) - 1.5, max(xs) + 1.5), rng.uniform(min(ys) - 1.5, max(ys) + 1.5)
        candidate = random_obstacle(spec.family, rng, spec, float(x), float(y))
        cx, cy, reach = bounding_circle(candidate)
        off_path = min(point_segment_distance((cx, cy), p, q) for p, q in legs(waypoints)) - reach >= loop.gap
        if off_path and _fits(candidate, waypoints, placed, loop):
            return candidate
    return None
