"""The obstacle draw: posts, low and standing obstacles by the world's fractions and sizes, in each family's
shapes; thin posts in the placement raster; the laser sees the novel shapes where their footprints are;
the smallest default post is resolved by the default camera where the controller must react."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterator
from dataclasses import replace
from functools import cache
from typing import Any

import numpy as np
import pytest

from pipeline.runtime.config import compose, container
from sim.bullet import connect, p
from sim.obstacles import (
    CLUSTER_PART,
    FAMILY_SHAPES,
    Footprints,
    ObstacleSpec,
    placed_footprint,
    random_cluster,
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
    slab_or_wide = o.shape in ("wall", "brick_wall", "polygon", "cluster")  # never drawn as posts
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
            edges = np.roll(corners, -1, axis=0) - corners
            turns = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
            assert len(corners) >= 3 and (turns > 0).all(), o  # every corner turns left
            assert np.hypot(*corners.T).max() <= sizes.round[1], o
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
         ObstacleSpec("cluster", 0.0, 0.0, random_cluster(np.random.default_rng(1), (0.15, 0.5)), 0.3)]


@pytest.mark.parametrize("obstacle", NOVEL, ids=lambda o: f"{o.shape}-{o.height}")
def test_the_laser_sees_compound_shapes_where_their_footprint_is(client: int, obstacle: ObstacleSpec) -> None:
    spec = replace(world("novel"), obstacle_count=(0, 0))
    obstacle = replace(obstacle, x=1.0, y=0.5)
    built = build_world(client, spec, extra_obstacles=(obstacle,))
    alone = Footprints()
    alone.add(*placed_footprint(obstacle))
    heights = [0.1, 0.19, 0.9 * obstacle.height]  # both robots' lasers, and near the top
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


def covered(robot: RobotParams, radius: float, distance: float) -> np.ndarray:
    """Pixels where a red post of `radius` stands `distance` m straight ahead of the camera (plain world)."""
    spec = replace(world(), obstacle_count=(0, 0), shadows=False)
    post = ObstacleSpec("cylinder", distance, 0.0, (radius,), 1.4, rgba=(1.0, 0.0, 0.0, 1.0))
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
