"""`record` in real PyBullet worlds: zero collisions per family, straight runs, sensor rates, determinism."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from pipeline.runtime.config import compose
from sim.geometry import beam_points, corridor_length
from sim.params import FAMILIES, AcquisitionParams, RobotParams, WorldSpec
from sim.rollout.recorder import AcquisitionStalled, record
from sim.simulator import Simulator
from sim.types import Recording

CONF = Path(__file__).resolve().parents[1] / "conf"
ROBOT = RobotParams.from_dict(yaml.safe_load((CONF / "robot" / "tiago.yaml").read_text()))
ACQUIRE = yaml.safe_load((CONF / "acquire" / "default.yaml").read_text())
ACQUIRE.pop("defaults")  # Hydra's composition list (the patrols' driver), no acquisition parameter
PARAMS = AcquisitionParams.from_dict(ACQUIRE)


def spec(family: str, seed: int) -> WorldSpec:
    return WorldSpec.from_dict(compose([f"world={family}"]).world, seed)  # with its obstacles group


def run(family: str, seed: int, n: int, params: AcquisitionParams = PARAMS) -> tuple[list[Recording], int]:
    with Simulator(spec(family, seed), ROBOT, seed) as sim:
        recordings = list(record(sim, params, n, np.random.default_rng(seed)))
        return recordings, sim.collisions


@pytest.fixture(scope="module", params=FAMILIES)
def family_run(request: pytest.FixtureRequest) -> tuple[list[Recording], int]:
    return run(request.param, seed=11, n=3)


def test_zero_collisions_with_default_parameters(family_run: tuple[list[Recording], int]) -> None:
    recordings, collisions = family_run
    assert len(recordings) == 3
    assert collisions == 0
    assert all(r.collisions == 0 for r in recordings)


def test_runs_are_straight_within_2cm_and_span_d(family_run: tuple[list[Recording], int]) -> None:
    for rec in family_run[0]:
        first = rec.ground_truth[0].pose
        xy = np.array([[o.pose.x - first.x, o.pose.y - first.y] for o in rec.ground_truth])
        lateral = -math.sin(first.yaw) * xy[:, 0] + math.cos(first.yaw) * xy[:, 1]
        assert np.abs(lateral).max() < 0.02  # off the line P_s starts on
        length = float(np.hypot(*xy[-1]))
        assert length == pytest.approx(PARAMS.recording_distance, abs=PARAMS.goal_slack + 0.02)
        assert math.dist((rec.start.x, rec.start.y), (first.x, first.y)) < 0.01
        last = rec.ground_truth[-1].pose
        assert math.dist((rec.goal.x, rec.goal.y), (last.x, last.y)) < 0.03


def test_sensor_rates_and_stamps(family_run: tuple[list[Recording], int]) -> None:
    for rec in family_run[0]:
        cam = np.diff([f.stamp for f in rec.camera])
        odo = np.diff([o.stamp for o in rec.odometry])
        assert np.allclose(cam, 1 / ROBOT.camera.rate_hz) and np.allclose(odo, 1 / ROBOT.odometry.rate_hz)
        assert len(rec.scans) == len(rec.camera) == pytest.approx(
            PARAMS.recording_distance / PARAMS.speed * ROBOT.camera.rate_hz, abs=5)
        assert [o.stamp for o in rec.odometry] == [g.stamp for g in rec.ground_truth]
        assert rec.camera[0].stamp > 1e9  # plausible bag times


def test_obstacle_runs_end_safe_d_before_the_obstacle(family_run: tuple[list[Recording], int]) -> None:
    for rec in family_run[0]:
        assert rec.kind == "obstacle"
        last = rec.scans[-1]
        angles = last.angles() + ROBOT.laser.mount_yaw
        l0 = float(last.ranges[np.argmin(np.abs(angles))])
        assert l0 == pytest.approx(PARAMS.safe_d, abs=0.05)  # P_g = L_0 - safe_d, measured again at P_g
        x, y = beam_points(last.ranges, angles)
        assert corridor_length(x, y, ROBOT.diameter) > ROBOT.radius + PARAMS.stop_distance


def test_empty_run_has_nothing_within_d_plus_safe_d() -> None:
    recordings, collisions = run("sparse", seed=12, n=2, params=replace(PARAMS, empty_every=1))
    assert [r.kind for r in recordings] == ["obstacle", "empty"]
    assert collisions == 0
    first = recordings[1].scans[0]
    x, y = beam_points(first.ranges, first.angles() + ROBOT.laser.mount_yaw)
    assert corridor_length(x, y, ROBOT.diameter + PARAMS.margin) > PARAMS.recording_distance + PARAMS.safe_d


def test_empty_runs_follow_the_run_wide_count_of_recordings() -> None:
    """Worlds of 2 recordings, empty_every 3: the run's third recording is followed by an empty run,
    in the same world (2 before) or opening the next (3 before). Counted per world, none would be."""
    params = replace(PARAMS, empty_every=3)
    kinds = {}
    for before in (0, 2, 3):
        with Simulator(spec("sparse", 12), ROBOT, 12) as sim:
            recordings = record(sim, params, 2, np.random.default_rng(12), recorded_before=before)
            kinds[before] = [r.kind for r in recordings]
    assert kinds == {0: ["obstacle", "obstacle"], 2: ["obstacle", "empty"], 3: ["empty", "obstacle"]}


def flatten(recordings: list[Recording]) -> list[np.ndarray]:
    arrays = []
    for rec in recordings:
        arrays += [f.rgb for f in rec.camera] + [s.ranges for s in rec.scans]
        arrays.append(np.array([[o.stamp, o.pose.x, o.pose.y, o.pose.yaw, o.linear, o.angular]
                                for o in rec.odometry + rec.ground_truth]))
    return arrays


def test_same_seed_gives_bitwise_identical_recordings() -> None:
    first, _ = run("dense", seed=13, n=1)
    again, _ = run("dense", seed=13, n=1)
    a, b = flatten(first), flatten(again)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    other, _ = run("dense", seed=14, n=1)
    assert not np.array_equal(flatten(other)[0], a[0])


def test_a_world_without_goals_stalls_instead_of_looping_forever() -> None:
    cramped = replace(spec("sparse", 1), arena_size=3.0, obstacle_count=(0, 0))  # L_0 < D + safe_d
    with Simulator(cramped, ROBOT, 1) as sim, pytest.raises(AcquisitionStalled, match="no recording"):
        next(record(sim, replace(PARAMS, timeout_s=2.0), 1, np.random.default_rng(0)))
