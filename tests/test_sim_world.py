"""Seeded worlds: families, determinism, footprint queries, textures."""

from __future__ import annotations

import colorsys
import math
from collections.abc import Iterator
from dataclasses import replace
from functools import cache
from pathlib import Path

import pytest

from pipeline.runtime.config import compose
from sim.bullet import connect, p
from sim.obstacles import ObstacleSpec, placed_footprint
from sim.params import FAMILIES, WorldSpec
from sim.textures import KNOWN_HUES, NOVEL_HUES, PALETTES, UNKNOWN_HUES
from sim.world import World, build_world

LASER_HEIGHT = float(compose().robot.laser.height_m)


@cache
def spec(family: str, seed: int = 3) -> WorldSpec:
    return WorldSpec.from_dict(compose([f"world={family}"]).world, seed)  # with its obstacles group


@pytest.fixture
def client() -> Iterator[int]:
    cid = connect()
    yield cid
    p.disconnect(physicsClientId=cid)


def summary(world: World) -> list[tuple]:
    return [(o.shape, o.x, o.y, o.spec.size, o.spec.rgba, o.spec.texture) for o in world.obstacles]


@pytest.mark.parametrize("family", FAMILIES)
def test_build_is_seeded_and_in_range(client: int, family: str) -> None:
    world = build_world(client, spec(family))
    lo, hi = spec(family).obstacle_count
    assert lo - 2 <= len(world.obstacles) <= hi  # a crowded draw may drop a couple
    other = connect()
    try:
        assert summary(build_world(other, spec(family))) == summary(world)
        assert summary(build_world(other, spec(family, seed=4))) != summary(world)
    finally:
        p.disconnect(physicsClientId=other)
    for o in world.obstacles:
        assert o.spec.height >= spec(family).obstacles.low.height[0] > LASER_HEIGHT  # the laser sees it
        polygons, circles = placed_footprint(o.spec)
        inner = polygons[0].mean(axis=0) if polygons else circles[0][:2]
        assert world.clearance(*inner) < 0.0  # its footprint is in the free-space queries


def test_family_shape_sets() -> None:
    shapes = {}
    for family in FAMILIES:
        cid = connect()
        worlds = [build_world(cid, spec(family, seed)) for seed in range(3)]
        shapes[family] = {o.shape for world in worlds for o in world.obstacles}
        p.disconnect(physicsClientId=cid)
    assert shapes["sparse"] <= {"box", "cylinder"}
    assert {"brick_wall", "wall"} <= shapes["dense"]
    assert shapes["unknown"].isdisjoint(shapes["sparse"] | shapes["dense"])
    assert shapes["novel"] == {"cone", "dome", "gate", "stack"}
    assert shapes["novel"].isdisjoint(shapes["sparse"] | shapes["dense"] | shapes["unknown"])
    assert {"polygon", "cluster"} <= shapes["assorted"] <= {"polygon", "cluster", "box", "cylinder"}
    assert shapes["assorted"].isdisjoint(shapes["unknown"] | shapes["novel"])  # neither held-out kind
    assert "compound" in shapes["composite"] and shapes["composite"] <= {"compound", "box", "cylinder"}
    assert shapes["composite"].isdisjoint(shapes["unknown"] | shapes["novel"])


def hue_band(rgba: tuple[float, ...]) -> str:
    h, s, _ = colorsys.rgb_to_hsv(*rgba[:3])
    deg = h * 360.0
    if s < 0.05:
        return "grey"
    if any(lo - 1 <= deg <= hi + 1 for lo, hi in UNKNOWN_HUES):
        return "unknown"
    if any(lo - 1 <= deg <= hi + 1 for lo, hi in NOVEL_HUES):
        return "novel"
    return "known" if any(lo - 1 <= deg <= hi + 1 for lo, hi in KNOWN_HUES) else "other"


def test_unknown_and_novel_palettes_are_disjoint(client: int) -> None:
    worlds = [build_world(client, spec(family)) for family in ("sparse", "dense", "assorted", "composite")]
    known = [hue_band(o.spec.rgba) for world in worlds for o in world.obstacles]
    unknown = [hue_band(o.spec.rgba) for o in build_world(client, spec("unknown")).obstacles]
    novel = [hue_band(o.spec.rgba) for o in build_world(client, spec("novel")).obstacles]
    assert set(known) <= {"known", "grey"}
    assert set(unknown) == {"unknown"}
    assert set(novel) == {"novel"}


def test_clearance_and_free_space_of_a_placed_box(client: int) -> None:
    world = build_world(client, replace(spec("sparse", 0), obstacle_count=(0, 0)),
                        extra_obstacles=(ObstacleSpec("box", 2.0, 1.0, (1.0, 0.4), yaw=math.pi / 2),))
    (box,) = world.obstacles
    assert box.radius == pytest.approx(math.hypot(0.5, 0.2))
    assert world.clearance(2.0, 1.0) == pytest.approx(-0.2)  # inside: depth to the nearest side
    assert world.clearance(2.5, 1.0) == pytest.approx(0.3)  # box turned by 90 deg: 0.2 m half-width in x
    assert world.clearance(2.0, 2.0) == pytest.approx(0.5)
    assert world.is_free(3.0, 1.0, 0.5) and not world.is_free(2.6, 1.0, 0.5)
    half = world.spec.arena_size / 2
    assert world.clearance(half - 0.1, 0.0) == pytest.approx(0.1)  # the arena wall


def test_texture_cache_is_deterministic(client: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SIM_TEXTURE_CACHE", str(tmp_path))
    first = summary(build_world(client, spec("dense")))
    files = sorted(f.name for f in tmp_path.iterdir())
    assert files and all(f.endswith(".png") for f in files)  # no temporaries left behind
    assert summary(build_world(client, spec("dense"))) == first
    assert sorted(f.name for f in tmp_path.iterdir()) == files


def test_training_floors_share_no_pattern_with_the_heldout_families() -> None:
    heldout = {f for family in ("unknown", "novel") for f in PALETTES[family].floor_patterns}
    for family in ("sparse", "dense", "assorted", "composite"):
        assert heldout.isdisjoint(PALETTES[family].floor_patterns), family
