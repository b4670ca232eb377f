"""Simulator: refused moves, laser (ROS inf convention), camera geometry and noise, odometry drift, stamps."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from pipeline.runtime.config import compose
from sim.obstacles import ObstacleSpec
from sim.params import Randomize, RobotParams, WorldSpec
from sim.simulator import STAMP_BASE, STAMP_PER_SEED, Simulator
from sim.types import Pose2D

CFG = compose(["world=sparse"])
ROBOT = RobotParams.from_dict(CFG.robot)
PLAIN = replace(WorldSpec.from_dict(CFG.world, 5), obstacle_count=(0, 0),
                randomize=Randomize(floor=False, walls=False, obstacles=False, light=False))
RED = (1.0, 0.0, 0.0, 1.0)


def sim_with(*obstacles: ObstacleSpec, robot: RobotParams = ROBOT, seed: int = 0) -> Simulator:
    return Simulator(PLAIN, robot, seed, start=Pose2D(0.0, 0.0, 0.0), extra_obstacles=obstacles)


@pytest.fixture
def box_ahead() -> Iterator[Simulator]:
    with sim_with(ObstacleSpec("box", 1.5, 0.0, (0.4, 2.0), rgba=RED)) as sim:
        yield sim


def test_move_into_an_obstacle_is_refused_and_counted(box_ahead: Simulator) -> None:
    sim = box_ahead
    blocked = [sim.step(0.5, 0.0, 0.05) for _ in range(60)]
    assert any(blocked) and sim.collisions == sum(blocked)
    x = sim.ground_truth().pose.x
    assert 1.3 - ROBOT.radius - 0.026 < x < 1.3 - ROBOT.radius  # stopped within one step of contact
    assert sim.world.clearance(x, 0.0) > ROBOT.radius
    assert not sim.step(0.0, 1.0, 0.05)  # turning in place on contact is fine


def test_scan_layout_and_range_to_a_post() -> None:
    with sim_with(ObstacleSpec("cylinder", 3.0, 0.0, (0.3,))) as sim:
        scan = sim.scan()
    assert scan.ranges.dtype == np.float32 and len(scan.ranges) == ROBOT.laser.beams
    assert scan.angle_min == pytest.approx(-math.radians(ROBOT.laser.fov_deg / 2))
    assert scan.angle_max == pytest.approx(math.radians(ROBOT.laser.fov_deg / 2))
    centre = np.abs(scan.angles()) < 0.01
    assert np.allclose(scan.ranges[centre], 2.7, atol=5 * ROBOT.laser.noise_std)
    assert np.isfinite(scan.ranges).all()  # the closed arena answers every beam within 10 m


def test_no_return_is_inf() -> None:
    short = replace(ROBOT, laser=replace(ROBOT.laser, range_max=2.0))
    with sim_with(ObstacleSpec("cylinder", 1.5, 0.0, (0.3,)), robot=short) as sim:
        ranges = sim.scan().ranges
    finite = ranges[np.isfinite(ranges)]
    assert 0 < len(finite) < len(ranges)  # the post answers, the far walls do not
    assert np.isinf(ranges).sum() > 500
    assert (finite >= short.laser.range_min).all() and (finite <= short.laser.range_max).all()


def bottom_centre_is_red(distance: float) -> bool:
    with sim_with(ObstacleSpec("box", distance + 0.1, 0.0, (0.2, 3.0), rgba=RED)) as sim:
        rgb = sim.camera().rgb.astype(int)
    r, g, b = rgb[-1, rgb.shape[1] // 2]
    return r > 2 * g and r > 2 * b


def test_camera_sees_the_floor_from_about_sixty_centimetres() -> None:
    near = ROBOT.camera.height_m / math.tan(math.radians(ROBOT.camera.pitch_deg + ROBOT.camera.vfov_deg / 2))
    assert near == pytest.approx(0.60, abs=0.02)
    assert bottom_centre_is_red(near - 0.15)  # a wall closer than that fills the bottom row
    assert not bottom_centre_is_red(near + 0.15)  # beyond it the bottom row is floor


def test_camera_frame_and_pixel_noise(box_ahead: Simulator) -> None:
    clean = box_ahead.camera()
    assert clean.rgb.shape == (ROBOT.camera.height, ROBOT.camera.width, 3) and clean.rgb.dtype == np.uint8
    assert np.array_equal(box_ahead.camera().rgb, clean.rgb)  # TinyRenderer is deterministic
    noisy_robot = replace(ROBOT, camera=replace(ROBOT.camera, noise_std=8.0))
    with sim_with(ObstacleSpec("box", 1.5, 0.0, (0.4, 2.0), rgba=RED), robot=noisy_robot) as noisy:
        frame = noisy.camera().rgb
    unclipped = (clean.rgb > 30) & (clean.rgb < 225)
    diff = (frame.astype(float) - clean.rgb)[unclipped]
    assert 6.0 < diff.std() < 10.0 and abs(diff.mean()) < 0.5


def test_odometry_drifts_ground_truth_does_not() -> None:
    with sim_with() as sim:
        for _ in range(80):
            sim.step(0.5, 0.0, 0.05)
        truth, odom = sim.ground_truth(), sim.odometry()
    assert truth.pose.x == pytest.approx(2.0, abs=1e-9) and truth.pose.y == pytest.approx(0.0, abs=1e-9)
    assert truth.linear == 0.5
    error = math.hypot(odom.pose.x - 2.0, odom.pose.y)
    assert 1e-5 < error < 0.05  # odometry is not ground truth, but close over 2 m
    assert abs(odom.pose.yaw) > 1e-5


def test_stamps_share_the_simulated_clock() -> None:
    with sim_with() as sim:
        assert sim.stamp_base == STAMP_BASE + STAMP_PER_SEED * PLAIN.seed
        sim.step(0.1, 0.0, 0.05)
        sim.step(0.1, 0.0, 0.05)
        stamps = {sim.camera().stamp, sim.scan().stamp, sim.odometry().stamp, sim.ground_truth().stamp}
    assert len(stamps) == 1
    assert stamps.pop() == pytest.approx(STAMP_BASE + STAMP_PER_SEED * PLAIN.seed + 0.1)


def test_simulators_are_independent_clients() -> None:
    with sim_with() as a, sim_with(ObstacleSpec("cylinder", 1.0, 0.0, (0.3,))) as b:
        assert a.client != b.client
        assert np.isfinite(a.scan().ranges).all()
        assert np.min(b.scan().ranges) < np.min(a.scan().ranges)
