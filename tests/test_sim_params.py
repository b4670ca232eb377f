"""Config groups to dataclasses: conf/ values arrive, stage keys are ignored, typos are errors."""

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest
from omegaconf import DictConfig, OmegaConf

from sim.params import AcquisitionParams, RobotParams, WorldSpec
from sim.typed import build_dataclass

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
    world_group = OmegaConf.create(world_of("dense"))
    world = WorldSpec.from_dict(world_group, seed=9)
    assert world.seed == 9
    assert_arrived(world, world_group, set())
    changed = perturbed(world_group)
    changed.obstacles.post.fraction, changed.obstacles.low.fraction = 0.25, 0.35  # changed, summing <= 1
    assert_arrived(WorldSpec.from_dict(changed, seed=9), changed, set())
    hash(world)  # frozen and hashable: lists became tuples


def group_of(name: str) -> dict[str, Any]:
    """A conf/ option file as a plain mapping, without Hydra's `defaults` list."""
    tree = OmegaConf.to_container(OmegaConf.load(CONF / name))
    assert isinstance(tree, dict)
    tree.pop("defaults", None)
    return tree


def world_of(family: str) -> dict[str, Any]:
    """A world option file with its `obstacles` group, as Hydra composes it."""
    return {"obstacles": group_of("world/obstacles/default.yaml"), **group_of(f"world/{family}.yaml")}


def test_typos_and_bad_values_are_errors() -> None:
    acquire, world = group_of("acquire/default.yaml"), world_of("dense")
    with pytest.raises(ValueError, match="recording_distanse"):
        AcquisitionParams.from_dict({**acquire, "recording_distanse": 3.0})
    with pytest.raises(ValueError, match="family"):
        WorldSpec.from_dict({**world, "family": "forest"}, seed=0)
    with pytest.raises(ValueError, match="inclusive range"):
        WorldSpec.from_dict({**world, "obstacle_count": [5, 2]}, seed=0)


def test_a_missing_key_is_an_error_naming_it_since_conf_holds_the_only_defaults() -> None:
    acquire = group_of("acquire/default.yaml")
    del acquire["safe_d"]
    with pytest.raises(ValueError, match=r"acquire\.safe_d: missing"):
        AcquisitionParams.from_dict(acquire)


@pytest.mark.parametrize(("key", "value", "message"), [
    ("camera.width", "80", r"robot\.camera\.width = '80': expected an integer"),
    ("camera.width", 80.0, r"robot\.camera\.width = 80\.0: expected an integer"),
    ("laser.beams", True, r"robot\.laser\.beams = True: expected an integer"),
    ("diameter", "wide", r"robot\.diameter = 'wide': expected a number"),
    ("camera", 3, r"robot\.camera = 3: expected a mapping \(CameraParams\)"),
])
def test_a_wrong_type_names_the_dotted_key_the_value_and_the_type(key: str, value: Any, message: str) -> None:
    robot = OmegaConf.load(CONF / "robot" / "tiago.yaml")
    OmegaConf.update(robot, key, value, force_add=True)
    with pytest.raises(ValueError, match=message):
        RobotParams.from_dict(robot)


def test_values_are_converted_by_the_annotations() -> None:
    world = world_of("dense")
    spec = WorldSpec.from_dict({**world, "arena_size": 14, "obstacle_count": [3, 4]}, seed=0)
    assert isinstance(spec.arena_size, float) and spec.arena_size == 14.0  # an int is a number
    assert spec.obstacle_count == (3, 4)  # a list becomes a tuple
    with pytest.raises(ValueError, match=r"world\.obstacle_count = \[3\]: expected a list of 2"):
        WorldSpec.from_dict({**world, "obstacle_count": [3]}, seed=0)
    with pytest.raises(ValueError, match=r"world\.obstacle_count\[1\] = 4\.5: expected an integer"):
        WorldSpec.from_dict({**world, "obstacle_count": [3, 4.5]}, seed=0)
    with pytest.raises(ValueError, match=r"world\.randomize\.light = 'yes': expected true or false"):
        WorldSpec.from_dict({**world, "randomize": {**world["randomize"], "light": "yes"}}, seed=0)


@dataclasses.dataclass(frozen=True)
class Selection:
    limit: float | None
    names: tuple[str, ...]


def test_an_optional_field_takes_null_and_a_variable_tuple_any_length() -> None:
    assert build_dataclass(Selection, {"limit": None, "names": []}) == Selection(None, ())
    assert build_dataclass(Selection, {"limit": 2, "names": ["a", "b"]}) == Selection(2.0, ("a", "b"))
    with pytest.raises(ValueError, match=r"limit = 'x': expected a number or null"):
        build_dataclass(Selection, {"limit": "x", "names": []})
