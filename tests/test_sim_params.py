"""Config groups to dataclasses: conf/ values arrive, stage keys are ignored, typos are errors."""

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from sim.params import AcquisitionParams, RobotParams, WorldSpec

CONF = Path(__file__).resolve().parents[1] / "conf"


def test_conf_groups_build_from_omegaconf() -> None:
    robot = RobotParams.from_dict(OmegaConf.load(CONF / "robot" / "tiago.yaml"))
    assert robot.radius == pytest.approx(0.27)
    assert (robot.camera.width, robot.camera.height) == (80, 64)
    assert robot.camera.vfov_deg == pytest.approx(47.83, abs=0.01)
    assert (robot.laser.beams, robot.laser.fov_deg, robot.odometry.rate_hz) == (666, 220.0, 20.0)
    # bags, workers, heldout, patrol: stage keys, ignored; `defaults` is Hydra's, not the group's
    group = OmegaConf.load(CONF / "acquire" / "default.yaml")
    acquire = AcquisitionParams.from_dict({k: v for k, v in group.items() if k != "defaults"})
    assert acquire.turn_deg == (60.0, 150.0) and acquire.recording_distance == 3.0
    world = WorldSpec.from_dict(OmegaConf.load(CONF / "world" / "dense.yaml"), seed=9)
    assert (world.family, world.seed, world.obstacle_count) == ("dense", 9, (12, 18))
    hash(world)  # frozen and hashable: lists became tuples


def test_typos_and_bad_values_are_errors() -> None:
    with pytest.raises(ValueError, match="recording_distanse"):
        AcquisitionParams.from_dict({"recording_distanse": 3.0})
    with pytest.raises(ValueError, match="family"):
        WorldSpec.from_dict({"family": "forest"}, seed=0)
    with pytest.raises(ValueError, match="inclusive range"):
        WorldSpec.from_dict({"family": "dense", "obstacle_count": [5, 2]}, seed=0)
