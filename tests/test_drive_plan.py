"""The drive stage's plan (validation and test loop sets, arms), its Wilson intervals and its failure
classes: from hand-made grids and from real PyBullet collisions of a blind robot."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pipeline import drive
from pipeline.driving.failures import Failure, FailureSettings, classify
from pipeline.evaluation.intervals import wilson_interval
from pipeline.runtime.config import compose
from pipeline.runtime.errors import ConfigError
from sim.control.mapped import VersionThree
from sim.control.motion import Blind, Motion
from sim.grid import LabelGrid
from sim.obstacles import Obstacle, ObstacleSpec
from sim.params import RobotParams, WorldSpec
from sim.rollout.episode import Contact, EpisodeResult, Limits, run_episode, touched_obstacle
from sim.rollout.scenarios import bounding_circle
from sim.simulator import Simulator
from sim.types import Pose2D

SMALL = ["drive.loops.validation=2", "drive.loops.validation_small=1", "drive.loops.test=3",
         "drive.loops.small=2", "drive.loops.blind=1", "drive.oracle_loops.validation=1",
         "drive.oracle_loops.validation_small=1", "drive.oracle_loops.test=2", "drive.oracle_loops.small=2"]
SETTINGS = FailureSettings(head_on_deg=30.0, near_m=1.0, free_below=0.5, stuck_window_s=20.0,
                           stuck_progress_m=0.5)
GRID = LabelGrid.from_settings(3.0, 16, "linear", math.radians(58.0), 5, 1.0)  # rows 0.2 m apart


def episodes(jobs: list[drive.EpisodeJob | drive.PrototypeJob]) -> list[drive.EpisodeJob]:
    return [job for job in jobs if isinstance(job, drive.EpisodeJob)]


def test_plan_drives_every_set_with_camera_and_the_oracle_and_blind_on_the_first_loops() -> None:
    jobs = drive.plan(compose(SMALL))
    assert jobs == drive.plan(compose(SMALL))  # the order is the results' order: it must not move
    runs = episodes(jobs)
    counts = {(loops, arm): sum((j.loops, j.arm) == (loops, arm) for j in runs)
              for loops in drive.SETS for arm in drive.ARMS}
    assert counts == {("val", "camera"): 6, ("val", "oracle"): 3, ("val", "blind"): 0,
                      ("val_small", "camera"): 3, ("val_small", "oracle"): 3, ("val_small", "blind"): 0,
                      ("test", "camera"): 9, ("test", "oracle"): 6, ("test", "blind"): 3,
                      ("small", "camera"): 6, ("small", "oracle"): 6, ("small", "blind"): 0}
    # the oracle's loops are the camera's first ones, seed for seed: the two arms compare loop by loop
    camera = {(j.loops, j.family, j.index): j.seed for j in runs if j.arm == "camera"}
    for job in (j for j in runs if j.arm == "oracle"):
        assert camera[(job.loops, job.family, job.index)] == job.seed
    assert {j.index for j in runs if (j.arm, j.loops) == ("oracle", "test")} == {0, 1}
    assert {j.family for j in runs if j.loops == "val"} == {"sparse", "dense", "novel"}
    assert {j.family for j in runs if j.loops == "val_small"} == {"sparse", "dense", "novel"}
    assert {j.family for j in runs if j.loops == "test"} == {"sparse", "dense", "unknown"}
    assert {j.family for j in runs if j.loops == "small"} == {"sparse", "dense", "unknown"}
    assert {j.index for j in runs if j.arm == "blind"} == {0}
    # the slow arms first, the prototype tests between, the fast blind episodes last
    kinds = [j.arm if isinstance(j, drive.EpisodeJob) else "prototype" for j in jobs]
    first = kinds.index("prototype")
    # the thesis' three, then one empty-floor test per family
    thesis = len(drive.PROTOTYPE_KINDS)
    floors = [j.kind for j in jobs if isinstance(j, drive.PrototypeJob)][thesis:]
    assert floors == [f"{drive.FLOOR}{family}" for family in compose(SMALL).drive.prototype.floor_families]
    tests = thesis + len(floors)
    assert set(kinds[:first]) == {"camera", "oracle"} and kinds[first:first + tests] == ["prototype"] * tests
    assert set(kinds[first + tests:]) == {"blind"}
    [shown] = [j for j in runs if j.record]
    assert (shown.loops, shown.arm, shown.family, shown.index) == ("test", "camera", "dense", 0)


def test_the_oracle_drives_at_most_the_sets_own_loops() -> None:
    runs = episodes(drive.plan(compose([*SMALL, "drive.oracle_loops.small=5"])))
    assert sum((j.loops, j.arm) == ("small", "oracle") for j in runs) == 2 * 3  # drive.loops.small=2


def test_an_oracle_only_plan_needs_no_model() -> None:
    jobs = drive.plan(compose([*SMALL, "drive.arms=[oracle]"]))
    assert all(isinstance(j, drive.EpisodeJob) and j.arm == "oracle" and not j.record for j in jobs)
    assert len(jobs) == 3 + 3 + 6 + 6


def test_small_obstacle_loops_hold_only_posts_and_low_obstacles_and_the_others_none() -> None:
    cfg = compose([*SMALL, "drive.loops.small=6", "drive.loops.test=6"])
    context = drive.make_context(cfg, None)
    sizes = context.world.obstacles
    kinds: dict[str, set[str]] = {name: set() for name in drive.SETS}
    for job in episodes(drive.plan(cfg)):
        if job.arm != "oracle":
            continue
        for spec in drive.scenario_of(job, context).obstacles:
            thin = bounding_circle(spec)[2] <= sizes.post.radius[1] * math.sqrt(2) + 1e-9
            low = spec.height <= sizes.low.height[1]
            kinds[job.loops].add("post" if thin else "low" if low else "standing")
    assert kinds == {"val": {"standing"}, "test": {"standing"}, "val_small": {"post", "low"},
                     "small": {"post", "low"}}


def test_only_the_camera_arm_widens_the_map_clearance() -> None:
    cfg = compose(["controller.memory.clearance=0.5", "controller.memory.camera_margin=0.15"])
    worker = drive.Worker.load(drive.make_context(cfg, None))
    clearance = {}
    for arm in ("camera", "oracle"):
        controller = worker.controller_for(arm)
        assert isinstance(controller, VersionThree)
        clearance[arm] = controller.memory.params.clearance
    assert clearance == pytest.approx({"camera": 0.65, "oracle": 0.5})
    assert isinstance(worker.controller_for("blind"), Blind)


@pytest.mark.parametrize(("override", "message"), [
    ("drive.validation_families=[sparse,unknown]", r"drive\.validation_families: 'unknown' is the held-out"),
    ("drive.families=[sparse,forest]", r"drive\.families: unknown families \['forest'\]"),
    ("drive.arms=[camera,laser]", r"drive\.arms: expected some of"),
    ("drive.loops.blind=4", r"drive\.loops\.blind = 4: blind drives the first test loops"),
])
def test_bad_drive_settings_name_their_key(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        drive.plan(compose([*SMALL, override]))


def test_wilson_interval_matches_values_computed_by_hand() -> None:
    # 0/10: centre = (z^2 / 2n) / (1 + z^2 / n) = 0.19208 / 1.38416, half-width the same: (0, 0.2775)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.27754), abs=1e-5)
    assert wilson_interval(10, 10) == pytest.approx((0.72246, 1.0), abs=1e-5)
    # 95/100: centre 0.93335, half-width 0.04510
    assert wilson_interval(95, 100) == pytest.approx((0.88825, 0.97846), abs=1e-5)
    assert wilson_interval(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(11, 10)


def collided(bearing_deg: float, reversing: bool = False, touched: str = "") -> EpisodeResult:
    b = math.radians(bearing_deg)
    contact = Contact(12.0, (1.0, 2.0, 0.5), (0.27 * math.cos(b), 0.27 * math.sin(b)), reversing, touched)
    return EpisodeResult(False, 1, 4, 1, 12.0, 5.0, 0.0, False, contact=contact)


def failure_of(result: EpisodeResult, grids: tuple[np.ndarray, np.ndarray] | None = None) -> Failure:
    failure = classify(result, SETTINGS, 0.2, grids, GRID)
    assert failure is not None
    return failure


def test_collisions_are_head_on_within_the_angle_and_side_swipes_beyond() -> None:
    assert failure_of(collided(0.0)).kind == "head_on"
    assert failure_of(collided(-29.0)).kind == "head_on"
    assert failure_of(collided(45.0)).kind == "side_swipe"
    assert failure_of(collided(180.0, reversing=True)).kind == "head_on"  # backing into it
    failure = failure_of(collided(45.0))
    assert (failure.x, failure.y, failure.time_s, failure.bearing_deg) == (1.0, 2.0, 12.0, 45.0)
    assert classify(EpisodeResult(True, 4, 4, 0, 80.0, 16.0, 0.2, False), SETTINGS, 0.2) is None


def test_a_contact_names_the_obstacle_it_touched_or_the_wall() -> None:
    plus = Obstacle(ObstacleSpec("plus", 2.0, 0.0, (0.8, 0.2), height=0.35), 0.4, -1)
    post = Obstacle(ObstacleSpec("cylinder", 0.0, 2.0, (0.05,), height=1.2), 0.05, -1)
    assert touched_obstacle([plus, post], (2.0, 0.41)) == "plus 0.35m"  # the bar's end, 1 cm off
    assert touched_obstacle([plus, post], (0.0, 1.94)) == "cylinder 1.20m"
    assert touched_obstacle([plus, post], (-5.0, -5.0)) == "wall"
    assert failure_of(collided(45.0, touched="plus 0.35m")).touched == "plus 0.35m"


def test_a_camera_collision_is_misjudged_only_when_the_oracle_saw_what_the_camera_called_free() -> None:
    oracle = np.zeros((16, 5))
    oracle[3:, 2] = 1.0  # an obstacle 0.6 m ahead, in the middle range
    free, seen = np.full((16, 5), 0.1), np.full((16, 5), 0.1)
    seen[4, 2] = 0.9
    assert failure_of(collided(0.0), (free, oracle)).kind == "misjudged"
    assert failure_of(collided(0.0), (seen, oracle)).kind == "head_on"  # seen, not avoided
    assert failure_of(collided(0.0), (free, np.zeros((16, 5)))).kind == "head_on"
    far = np.zeros((16, 5))
    far[8:, 2] = 1.0  # only beyond the near rows (1.6 m)
    assert failure_of(collided(0.0), (free, far)).kind == "head_on"
    # a contact beside the span looks into the outermost range on its side
    left = np.zeros((16, 5))
    left[:3, 0] = 1.0
    assert failure_of(collided(70.0), (free, left)).kind == "misjudged"
    assert failure_of(collided(-70.0), (free, left)).kind == "side_swipe"


def test_a_timeout_says_whether_the_robot_was_stuck() -> None:
    moving = [(0.05 * k, 0.0, 0.0) for k in range(751)]  # 0.05 m a step to the end
    still = [*moving[:500], *([moving[500]] * 251)]  # no progress over the last 50 s
    for trajectory, stuck in ((moving, False), (still, True)):
        result = EpisodeResult(False, 2, 4, 0, 150.0, 30.0, 0.1, True, trajectory=trajectory)
        failure = failure_of(result)
        assert (failure.kind, failure.stuck, failure.x) == ("timeout", stuck, trajectory[-1][0])


def test_a_blind_robot_hits_the_post_ahead_head_on_and_grazes_the_post_beside() -> None:
    cfg = compose()
    robot = RobotParams.from_dict(cfg.robot)
    world = replace(WorldSpec.from_dict(cfg.world, 3), obstacle_count=(0, 0))
    motion = Motion(speed=0.4, gain=1.5, heading_gate=math.radians(25), max_linear=robot.max_linear,
                    max_angular=robot.max_angular, goal_tolerance=0.3)
    post = 0.2
    for lateral, expected in ((0.0, "head_on"), (robot.radius + post - 0.05, "side_swipe")):
        spec = ObstacleSpec("cylinder", 1.5, lateral, (post,), 1.0, 0.0, (0.2, 0.3, 0.7, 1.0))
        with Simulator(world, robot, 3, start=Pose2D(0.0, 0.0, 0.0), extra_obstacles=(spec,)) as sim:
            result = run_episode(sim, [(4.0, 0.0)], Blind(motion), lambda s: None, lambda _: None,
                                 Limits(0.2, 20.0, 1, 0.3), robot.radius)
        assert result.collisions == 1 and result.contact is not None
        assert failure_of(result).kind == expected, result.contact
        # the touched point lies on the post's surface (to the 5-degree probing), seen from the robot
        x, y = result.contact.point
        robot_x, robot_y, _ = result.contact.pose
        assert abs(math.hypot(robot_x + x - 1.5, robot_y + y - lateral) - post) < 0.03
