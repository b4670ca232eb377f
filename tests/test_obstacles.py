"""The obstacle draw: posts, low and standing obstacles by the world's fractions and sizes, in each family's
shapes (a compound's parts joined, each above the lasers); thin posts in the placement raster; the laser sees
the novel shapes where their footprints are;
the smallest default post is resolved by the default camera where the controller must react."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterator
from dataclasses import replace
from functools import cache
from typing import Any

import cv2
import numpy as np
import pytest

from pipeline.runtime.config import compose, container
from sim.bullet import connect, p
from sim.obstacles import (
    CLUSTER_PART,
    COMPOUND_TAPER,
    FAMILY_SHAPES,
    LASER_CLEARANCE,
    Footprints,
    ObstacleSpec,
    compound_parts,
    placed_footprint,
    random_cluster,
    random_compound,
    random_obstacle,
    random_polygon,
)
from sim.params import FAMILIES, Randomize, RobotParams, WorldSpec
from sim.simulator import Simulator
from sim.types import Pose2D
from sim.world import RASTER_RES, build_world

CFG = compose()
ROBOT = RobotParams.from_dict(CFG.robot)
PLAIN = Randomize(floor=False, walls=False, obstacles=False, light=False)
DRAWS = 4000


@cache
def world(family: str = "dense", **sizes: float) -> WorldSpec:
    """The default world of `family`, plain looks (no textures: fast draws), post/low fractions changed."""
    spec = replace(WorldSpec.from_dict(CFG.world, seed=1), family=family, randomize=PLAIN)
    post = replace(spec.obstacles.post, fraction=sizes.get("post", spec.obstacles.post.fraction))
    low = replace(spec.obstacles.low, fraction=sizes.get("low", spec.obstacles.low.fraction))
    return replace(spec, obstacles=replace(spec.obstacles, post=post, low=low))


def half_width(o: ObstacleSpec) -> float:
    """What a post's `radius` is for each shape: a square box post is two radii wide."""
    return o.size[0] / 2 if o.shape == "box" else o.size[0]


def kind(o: ObstacleSpec, spec: WorldSpec) -> str:
    """Post, low or standing, told from the drawn obstacle alone: posts are thinner than any standing
    footprint, low ones lower than any standing height."""
    sizes = spec.obstacles
    if o.height <= sizes.low.height[1]:
        return "low"
    slab_or_wide = o.shape in ("wall", "brick_wall", "polygon", "cluster", "compound")  # never drawn as posts
    thin = not slab_or_wide and half_width(o) <= sizes.post.radius[1]
    return "post" if thin else "standing"


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize(("post", "low"), [(0.15, 0.15), (0.3, 0.05)])
def test_draw_follows_the_fractions_and_the_size_ranges(family: str, post: float, low: float) -> None:
    spec = world(family, post=post, low=low)
    sizes, shapes = spec.obstacles, FAMILY_SHAPES[family]
    rng = np.random.default_rng(5)
    drawn = [random_obstacle(family, rng, spec, 0.0, 0.0) for _ in range(DRAWS)]
    kinds = Counter(kind(o, spec) for o in drawn)
    for name, share in (("post", post), ("low", low), ("standing", 1 - post - low)):
        noise = 4 * math.sqrt(share * (1 - share) / DRAWS)  # 4 binomial standard deviations
        assert abs(kinds[name] / DRAWS - share) <= noise, (name, kinds)
    for o in drawn:
        which = kind(o, spec)
        lo, hi = {"post": sizes.height, "low": sizes.low.height, "standing": sizes.height}[which]
        if which == "standing" and o.shape in ("wall", "brick_wall"):
            slab = sizes.wall if o.shape == "wall" else sizes.brick_wall
            lo, hi = slab.height
            assert slab.length[0] <= o.size[0] <= slab.length[1], o
            assert slab.width[0] <= o.size[1] <= slab.width[1], o
        assert lo <= o.height <= hi, o
        assert o.shape in getattr(shapes, which), o
        if which == "post":
            assert sizes.post.radius[0] <= half_width(o) <= sizes.post.radius[1], o
        elif o.shape in ("box", "stack"):
            assert all(sizes.box[0] <= side <= sizes.box[1] for side in o.size), o
        elif o.shape in ("cylinder", "tiered", "cone"):
            assert sizes.round[0] <= o.size[0] <= sizes.round[1], o
        elif o.shape == "prism":
            assert sizes.prism[0] <= o.size[0] <= sizes.prism[1] and o.size[1] in sizes.prism_sides, o
        elif o.shape in ("plus", "ell", "gate"):
            assert sizes.bar.length[0] <= o.size[0] <= sizes.bar.length[1], o
            assert sizes.bar.width[0] <= o.size[1] <= sizes.bar.width[1], o
        elif o.shape == "polygon":  # convex, counter-clockwise, within the round sizes' reach
            corners = np.reshape(o.size, (-1, 2))
            assert convex_ccw(corners), o
            assert np.hypot(*corners.T).max() <= sizes.round[1], o
        elif o.shape == "compound":
            parts = compound_parts(o.size)
            assert 2 <= len(parts) <= 3 and all(convex_ccw(part.base) for part in parts), o
            assert parts[0].height == o.height and all(
                min(o.height, LASER_CLEARANCE) <= part.height <= o.height for part in parts), o
            lo, hi = COMPOUND_TAPER
            assert all(part.top == 1.0 or lo <= part.top <= hi for part in parts), o
            assert pieces([part.base for part in parts]) == 1, o
        elif o.shape == "cluster":  # 2 or 3 cylinders, each touching another
            x, y, r = np.reshape(o.size, (-1, 3)).T
            lo, hi = CLUSTER_PART * np.asarray(sizes.round)
            assert 2 <= len(r) <= 3 and ((lo <= r) & (r <= hi)).all(), o
            gaps = np.hypot(x[:, None] - x, y[:, None] - y) - r[:, None] - r
            np.fill_diagonal(gaps, np.inf)
            assert (gaps.min(axis=1) < 0).all(), o  # overlaps its neighbour: one footprint
        if o.shape == "dome":  # the cap rests on a plinth: no wider than it and above the floor
            assert o.size[0] <= min(sizes.round[1], 0.8 * o.height) + 1e-12, o
        if o.shape == "cone":
            assert 0.0 <= o.size[1] <= o.size[0], o  # narrowing upwards: no overhang


def convex_ccw(corners: np.ndarray) -> bool:
    """At least three corners, each turning left."""
    edges = np.roll(corners, -1, axis=0) - corners
    turns = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
    return len(corners) >= 3 and bool((turns > 0).all())


def raster(polygons: list[np.ndarray], cell: float = 0.005) -> np.ndarray:
    """The convex polygons' union as a mask of `cell` m squares."""
    corners = np.concatenate(polygons)
    lo = corners.min(0) - 2 * cell
    shape = np.ceil((corners.max(0) + 2 * cell - lo) / cell).astype(int)
    mask = np.zeros((shape[1], shape[0]), np.uint8)
    for q in polygons:
        cv2.fillConvexPoly(mask, np.round((q - lo) / cell).astype(np.int32), 1)
    return mask


def pieces(polygons: list[np.ndarray]) -> int:
    """How many separate pieces the polygons' union makes."""
    return cv2.connectedComponents(raster(polygons))[0] - 1  # less the background


def test_compound_footprints_are_joined_and_mostly_concave() -> None:
    rng = np.random.default_rng(2)
    outlines = [[part.base for part in compound_parts(random_compound(rng, (0.15, 0.5), 1.0))]
                for _ in range(300)]
    assert all(pieces(parts) == 1 for parts in outlines)
    # concave where the union covers clearly less than its convex hull (a convex outline is its own hull)
    hulls = [cv2.convexHull(np.concatenate(parts).astype(np.float32))[:, 0, :] for parts in outlines]
    share = [raster(parts).sum() / raster([hull]).sum() for parts, hull in zip(outlines, hulls, strict=True)]
    assert np.mean(np.less(share, 0.97)) > 0.5


def test_sizes_out_of_order_or_fractions_over_one_are_refused_naming_the_key() -> None:
    base = container(CFG.world)

    def changed(**groups: dict[str, Any]) -> WorldSpec:
        return WorldSpec.from_dict({**base, "obstacles": {**base["obstacles"], **groups}}, seed=0)

    with pytest.raises(ValueError, match=r"world\.obstacles\.post\.radius = \[0\.08, 0\.03\]"):
        changed(post={"fraction": 0.1, "radius": [0.08, 0.03]})
    with pytest.raises(ValueError, match=r"post\.fraction \+ low\.fraction = 1\.2"):
        changed(post={"fraction": 0.6, "radius": [0.03, 0.08]}, low={"fraction": 0.6, "height": [0.25, 0.45]})


@pytest.fixture
def client() -> Iterator[int]:
    cid = connect()
    yield cid
    p.disconnect(physicsClientId=cid)


@pytest.mark.parametrize("shape", ["cylinder", "box"])
def test_a_thin_post_marks_its_raster_cell_and_keeps_exact_clearance(client: int, shape: str) -> None:
    spec = replace(world(), obstacle_count=(0, 0))
    radius = 0.015  # a 3 cm post in a 5 cm raster
    size = (radius,) if shape == "cylinder" else (2 * radius, 2 * radius)
    post = ObstacleSpec(shape, 1.012, -0.537, size, 1.0)  # off the raster's cell centres
    built = build_world(client, spec, extra_obstacles=(post,))
    cells = round(spec.arena_size / 2 / RASTER_RES)
    centre = (round(post.y / RASTER_RES) + cells, round(post.x / RASTER_RES) + cells)
    assert built._free[centre] == 0  # its own cell is occupied
    assert built.clearance(post.x + 0.2, post.y) == pytest.approx(0.2 - radius)  # exact, not rastered
    assert built.clearance(post.x, post.y - 0.1) == pytest.approx(0.1 - radius)
    assert built.clearance(post.x, post.y) == pytest.approx(-radius)
    assert not built.is_free(post.x + 0.2, post.y, 0.19) and built.is_free(post.x + 0.2, post.y, 0.18)
    gap = spec.min_gap
    near = ObstacleSpec("cylinder", post.x + gap - 0.1, post.y, (0.05,), 1.0)  # 0.85 m surface to surface
    far = ObstacleSpec("cylinder", post.x + gap + 0.2, post.y, (0.05,), 1.0)  # 1.15 m
    assert not built.fits(near, gap) and built.fits(far, gap)


def distance_to_footprint(footprints: Footprints, origin: np.ndarray, direction: np.ndarray) -> float:
    """Where the ray from `origin` first enters the footprint, by bisection on the exact clearance."""
    lo, hi = 0.0, 0.0
    while footprints.clearance(*(origin + hi * direction)) > 0.0:
        lo, hi = hi, hi + 0.01
    for _ in range(40):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if footprints.clearance(*(origin + mid * direction)) > 0.0 else (lo, mid)
    return hi


NOVEL = [ObstacleSpec("cone", 0.0, 0.0, (0.4, 0.1), 1.1, yaw=0.4),
         ObstacleSpec("cone", 0.0, 0.0, (0.04, 0.03), 1.0),  # a tapering post
         ObstacleSpec("dome", 0.0, 0.0, (0.3,), 0.9),
         ObstacleSpec("gate", 0.0, 0.0, (1.1, 0.2), 1.2, yaw=0.7),
         ObstacleSpec("stack", 0.0, 0.0, (0.9, 0.5), 1.0, yaw=-0.5),
         ObstacleSpec("stack", 0.0, 0.0, (0.6, 0.4), 0.3),  # a low one
         ObstacleSpec("polygon", 0.0, 0.0, random_polygon(np.random.default_rng(0), 0.4), 0.8, yaw=0.3),
         ObstacleSpec("cluster", 0.0, 0.0, random_cluster(np.random.default_rng(1), (0.15, 0.5)), 0.3),
         ObstacleSpec("compound", 0.0, 0.0, random_compound(np.random.default_rng(3), (0.15, 0.5), 1.0), 1.0,
                      yaw=0.9)]


@pytest.mark.parametrize("obstacle", NOVEL, ids=lambda o: f"{o.shape}-{o.height}")
def test_the_laser_sees_compound_shapes_where_their_footprint_is(client: int, obstacle: ObstacleSpec) -> None:
    spec = replace(world("novel"), obstacle_count=(0, 0))
    obstacle = replace(obstacle, x=1.0, y=0.5)
    built = build_world(client, spec, extra_obstacles=(obstacle,))
    alone = Footprints()
    alone.add(*placed_footprint(obstacle))
    lowest = min(part.height for part in compound_parts(obstacle.size)) if obstacle.shape == "compound" \
        else obstacle.height
    heights = [0.1, 0.19, 0.9 * lowest]  # both robots' lasers, and near the (lowest part's) top
    for angle in np.linspace(0, 2 * math.pi, 12, endpoint=False):
        origin = np.array([obstacle.x, obstacle.y]) + 2.0 * np.array([math.cos(angle), math.sin(angle)])
        aim = np.array([obstacle.x, obstacle.y]) - origin
        direction = aim / np.linalg.norm(aim)
        expected = distance_to_footprint(alone, origin, direction)
        for z in heights:
            start, end = [*origin, z], [*(origin + 3.0 * direction), z]
            body, _, fraction, _, _ = p.rayTest(start, end, physicsClientId=client)[0]
            assert body == built.obstacles[0].body_id, (angle, z)
            # round footprints are circumscribed 32-gons in the collision mesh: 0.5 % of the radius
            assert 3.0 * fraction == pytest.approx(expected, abs=0.005), (angle, z)


def covered(robot: RobotParams, radius: float, distance: float,
            obstacle: ObstacleSpec | None = None) -> np.ndarray:
    """Pixels where a red post of `radius` (or `obstacle`, red) stands `distance` m straight ahead of the
    camera (plain world)."""
    spec = replace(world(), obstacle_count=(0, 0), shadows=False)
    post = ObstacleSpec("cylinder", distance, 0.0, (radius,), 1.4) if obstacle is None else obstacle
    post = replace(post, x=distance, y=0.0, rgba=(1.0, 0.0, 0.0, 1.0))
    images = []
    for extra in ((), (post,)):
        with Simulator(spec, robot, 0, start=Pose2D(0.0, 0.0, 0.0), extra_obstacles=extra) as sim:
            images.append(sim.camera().rgb.astype(int))
    return np.abs(images[1] - images[0]).sum(axis=2) > 0


def test_the_smallest_default_post_covers_a_full_column_where_the_controller_must_react() -> None:
    radius = world().obstacles.post.radius[0]
    mask = covered(ROBOT, radius, 1.5)  # the controller's horizon (conf/controller)
    rows = np.flatnonzero(mask.any(axis=1))
    assert len(rows) > ROBOT.camera.height / 4 and np.all(np.diff(rows) == 1)  # one unbroken upright mark
    full = mask[rows[0]:rows[-1] + 1].all(axis=0)
    assert full.sum() >= 1  # at least one image column is post from its top to its foot
    centre = ROBOT.camera.width / 2
    assert np.all(np.abs(np.flatnonzero(mask.any(axis=0)) + 0.5 - centre) < 3)  # straight ahead, nowhere else


def test_a_compound_is_drawn_stepped_and_tapering_as_its_parts_say() -> None:
    square = (-0.25, -0.25, 0.25, -0.25, 0.25, 0.25, -0.25, 0.25)

    def one_part(top: float, height: float, distance: float) -> np.ndarray:
        part = ObstacleSpec("compound", 0.0, 0.0, (4.0, top, height, *square), 1.0)
        return covered(ROBOT, 0.0, distance, part)

    straight, tapered = one_part(1.0, 1.0, 2.0), one_part(0.4, 1.0, 2.0)
    rows = np.flatnonzero(straight.any(axis=1))
    high, low = rows[0], rows[-1]  # the view's top edge, about half a metre up; the floor
    assert tapered[high].sum() < 0.8 * straight[high].sum()  # narrower up the part
    assert tapered[low].sum() >= 0.85 * straight[low].sum()  # about the same base (the rows sample above it)
    tall, short = one_part(1.0, 1.0, 1.2), one_part(1.0, 0.3, 1.2)
    assert np.flatnonzero(short.any(axis=1))[0] > np.flatnonzero(tall.any(axis=1))[0] + 3  # its top lower


@pytest.mark.parametrize("yaw", [0.0, 0.3])
def test_a_square_polygon_is_drawn_as_the_box_of_its_footprint(yaw: float) -> None:
    square = (-0.25, -0.25, 0.25, -0.25, 0.25, 0.25, -0.25, 0.25)
    box = covered(ROBOT, 0.0, 2.0, ObstacleSpec("box", 0.0, 0.0, (0.5, 0.5), 1.0, yaw=yaw))
    polygon = covered(ROBOT, 0.0, 2.0, ObstacleSpec("polygon", 0.0, 0.0, square, 1.0, yaw=yaw))
    # the same pixels: its near faces drawn, down to the floor (drawn inside out, its far faces showed)
    assert (box & polygon).sum() >= 0.97 * (box | polygon).sum()
