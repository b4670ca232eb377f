"""Config groups to dataclasses: conf/ values arrive, stage keys are ignored, typos are errors."""

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest
from omegaconf import DictConfig, OmegaConf

from sim.params import AcquisitionParams, RobotParams, WorldSpec

CONF = Path(__file__).resolve().parents[1] / "conf"


def assert_arrived(built: Any, group: Mapping[str, Any], ignored: set[str]) -> None:
    """Every key of the YAML group, nested groups included, is the built dataclass's value (lists as
    tuples); `ignored` keys belong to someone else and must not have become fields."""
    names = {f.name for f in dataclasses.fields(built)}
    assert not ignored & names
    for key, value in group.items():
        if key in ignored:
            continue
        field_value = getattr(built, key)
        if isinstance(value, DictConfig):
            assert_arrived(field_value, value, set())
        elif OmegaConf.is_list(value):
            assert field_value == tuple(value), key
        else:
            assert field_value == value, key


def perturbed(group: DictConfig) -> DictConfig:
    """The group with every number and flag changed (order of ranges kept), so a value the build drops
    in favour of a dataclass default shows up; strings (names, interpolations) stay."""
    def change(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: change(v) for k, v in value.items()}
        if isinstance(value, list):
            return [change(v) for v in value]
        if isinstance(value, bool):
            return not value
        if isinstance(value, int | float):
            return value * 2 + 1
        return value

    return OmegaConf.create(change(OmegaConf.to_container(group, resolve=False)))


def test_conf_groups_build_from_omegaconf() -> None:
    robot_group = OmegaConf.load(CONF / "robot" / "tiago.yaml")
    robot = RobotParams.from_dict(robot_group)
    assert_arrived(robot, robot_group, {"topics", "frames"})
    changed = perturbed(robot_group)
    assert_arrived(RobotParams.from_dict(changed), changed, {"topics", "frames"})
    assert robot.radius == pytest.approx(robot.diameter / 2)
    # square pixels: the vertical FOV follows from the horizontal one and the aspect ratio
    camera = robot.camera
    assert math.tan(math.radians(camera.vfov_deg) / 2) == pytest.approx(
        math.tan(math.radians(camera.hfov_deg) / 2) * camera.height / camera.width)
    # bags, workers, heldout, patrol: stage keys, ignored; `defaults` is Hydra's, not the group's
    group = OmegaConf.load(CONF / "acquire" / "default.yaml")
    group = OmegaConf.create({k: v for k, v in group.items() if k != "defaults"})
    acquire = AcquisitionParams.from_dict(group)
    stage_keys = set(group) - {f.name for f in dataclasses.fields(AcquisitionParams)}
    assert_arrived(acquire, group, stage_keys)
    assert_arrived(AcquisitionParams.from_dict(perturbed(group)), perturbed(group), stage_keys)
    assert all(isinstance(angle, float) for angle in acquire.turn_deg)
    world_group = OmegaConf.load(CONF / "world" / "dense.yaml")
    world = WorldSpec.from_dict(world_group, seed=9)
    assert world.seed == 9
    assert_arrived(world, world_group, set())
    assert_arrived(WorldSpec.from_dict(perturbed(world_group), seed=9), perturbed(world_group), set())
    hash(world)  # frozen and hashable: lists became tuples


def test_typos_and_bad_values_are_errors() -> None:
    with pytest.raises(ValueError, match="recording_distanse"):
        AcquisitionParams.from_dict({"recording_distanse": 3.0})
    with pytest.raises(ValueError, match="family"):
        WorldSpec.from_dict({"family": "forest"}, seed=0)
    with pytest.raises(ValueError, match="inclusive range"):
        WorldSpec.from_dict({"family": "dense", "obstacle_count": [5, 2]}, seed=0)
