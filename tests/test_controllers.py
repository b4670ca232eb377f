"""Greenlight (eq. 13), eq. 11 across the wrap, each controller's reaction to hand-made grids and the
laser oracle's grid geometry."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pipeline.labelling.oracle import laser_grid
from pipeline.runtime.config import compose
from sim.control.bug import VisBug
from sim.control.controllers import make_controller, make_memory
from sim.control.intermediary import VersionOne, VersionTwo
from sim.control.motion import Blind, Motion, bearing, goal_reached, polar_goal
from sim.control.occupancy import OccupancyMap
from sim.control.zones import Greenlight, greenlight, zone_columns
from sim.grid import LabelGrid
from sim.types import Pose2D
from testing.scans import scan_of

P, R = 16, 5
MOTION = Motion(speed=0.4, gain=1.5, heading_gate=math.radians(25), max_linear=0.5, max_angular=1.0,
                goal_tolerance=0.3)
ORIGIN = Pose2D(0.0, 0.0, 0.0)
AHEAD = (5.0, 0.0)
LAYOUT = LabelGrid.from_settings(3.0, P, "linear", math.radians(58), R, 1.0)


def grid_with(columns: list[int], rows: slice = slice(None), value: float = 1.0) -> np.ndarray:
    grid = np.zeros((P, R), np.float32)
    grid[rows, columns] = value
    return grid


def v1() -> VersionOne:
    return VersionOne(MOTION, threshold=0.5, max_detour_deg=120.0, side_threshold=0.3, distance=1.0,
                      small_deg=35.0, large_deg=60.0, around_deg=90.0)


def v2(memory: OccupancyMap | None = None) -> VersionTwo:
    return VersionTwo(MOTION, threshold=0.5, max_detour_deg=120.0, rows=8, slow_speed=0.2, near=(65.0, 0.9),
                      far=(35.0, 1.6), wall_deg=90.0, memory=memory)


def memory() -> OccupancyMap:
    """The map of the v2 config."""
    return make_memory(compose(["controller=v2"]).controller.memory, LAYOUT)


def subgoal_angle(pose: Pose2D, subgoal: tuple[float, float]) -> float:
    return math.atan2(subgoal[1] - pose.y, subgoal[0] - pose.x) - pose.yaw


# --- trajectory functions --------------------------------------------------------------------


@pytest.mark.parametrize(("yaw", "direction", "expected"), [
    (3.0, -3.0, 2 * math.pi - 6.0),     # just across +pi: a small left turn, not almost a full right
    (-3.0, 3.0, 6.0 - 2 * math.pi),     # just across -pi: a small right turn
    (0.1, -0.1, -0.2),                  # across 0, where theta_alt flips
    (-0.1, 0.1, 0.2),
    (math.pi / 2, -math.pi / 2 + 0.1, -math.pi + 0.1),
    (0.5, 1.5, 1.0),
])
def test_eq11_turns_the_short_way_across_the_wrap(yaw: float, direction: float, expected: float) -> None:
    goal = (math.cos(direction), math.sin(direction))
    assert bearing(Pose2D(0.0, 0.0, yaw), goal) == pytest.approx(expected, abs=1e-9)


def test_move_towards_goal_turns_in_place_first_and_drives_when_facing() -> None:
    behind = MOTION.towards(ORIGIN, (-1.0, 0.1))
    assert behind.linear == 0.0 and behind.angular == pytest.approx(1.0)
    ahead = MOTION.towards(ORIGIN, AHEAD)
    assert ahead.linear == pytest.approx(0.4) and ahead.angular == pytest.approx(0.0)


def test_goal_threshold_and_transfer_coordinate() -> None:
    assert goal_reached(Pose2D(1.0, 1.0, 0.0), (1.2, 1.1), 0.3)
    assert not goal_reached(Pose2D(1.0, 1.0, 0.0), (1.4, 1.1), 0.3)
    x, y = polar_goal(Pose2D(1.0, 2.0, math.pi / 2), math.pi / 2, 1.0)  # left of facing +y is -x
    assert (x, y) == pytest.approx((0.0, 2.0))


# --- greenlight ------------------------------------------------------------------------------


@pytest.mark.parametrize(("ranges", "expected"), [
    (3, ([0], [1], [2])), (4, ([0], [1, 2], [3])), (5, ([0, 1], [2], [3, 4])),
    (7, ([0, 1, 2], [3], [4, 5, 6])),
])
def test_zone_columns_generalize_the_thesis_split(ranges: int, expected: tuple[list[int], ...]) -> None:
    assert tuple(list(range(ranges))[cols] for cols in zone_columns(ranges)) == expected


@pytest.mark.parametrize("combination", list(itertools.product([False, True], repeat=3)))
def test_greenlight_gives_each_of_the_eight_combinations(combination: tuple[bool, bool, bool]) -> None:
    grid = np.zeros((P, R), np.float32)
    for blocked, cols in zip(combination, zone_columns(R), strict=True):
        grid[:, cols] = 0.9 if blocked else 0.1
    assert greenlight(grid, 0.5) == Greenlight(*combination)


def test_greenlight_thresholds_the_zone_mean() -> None:
    grid = grid_with([0], value=1.0)  # one of two left columns: mean 0.5, not above 0.5
    assert greenlight(grid, 0.5) == Greenlight(False, False, False)
    assert greenlight(grid, 0.4) == Greenlight(True, False, False)


# --- version 1 -------------------------------------------------------------------------------

V1_REACTIONS = [
    ([], None),                  # F F F: keep going
    ([3, 4], 35.0),              # F F T: outer left
    ([2, 3, 4], 60.0),           # F T T: further left
    ([0, 1], -35.0),             # T F F: outer right
    ([0, 1, 2], -60.0),          # T T F: further right
    ([0, 4], None),              # T F T with free columns beside the mid: pass through the middle
]


@pytest.mark.parametrize(("columns", "angle_deg"), V1_REACTIONS)
def test_version_one_reacts_to_the_greenlight(columns: list[int], angle_deg: float | None) -> None:
    controller = v1()
    command = controller.act(grid_with(columns), ORIGIN, AHEAD)
    if angle_deg is None:
        assert controller.subgoal is None and command.linear > 0
    else:
        assert controller.subgoal is not None and command.linear == 0.0
        assert math.degrees(subgoal_angle(ORIGIN, controller.subgoal)) == pytest.approx(angle_deg)
        assert math.copysign(1.0, command.angular) == math.copysign(1.0, angle_deg)


def test_version_one_narrow_gap_and_middle_and_wall_choose_the_freer_side() -> None:
    gap = grid_with([0, 1, 3, 4])                        # T F T, columns beside the mid blocked
    gap[:, [0, 1]] = 0.7                                 # the left a little freer
    controller = v1()
    controller.act(gap, ORIGIN, AHEAD)
    assert math.degrees(subgoal_angle(ORIGIN, controller.subgoal)) == pytest.approx(60.0)
    middle = grid_with([2])                              # F T F: left or right by the zone means
    middle[:, 4] = 0.4
    controller = v1()
    controller.act(middle, ORIGIN, AHEAD)
    assert math.degrees(subgoal_angle(ORIGIN, controller.subgoal)) == pytest.approx(60.0)
    controller = v1()
    controller.act(grid_with([0, 1, 2, 3, 4]), ORIGIN, (5.0, -1.0))   # T T T, tie: towards the goal
    assert math.degrees(subgoal_angle(ORIGIN, controller.subgoal)) == pytest.approx(-90.0)


def test_version_one_goes_to_the_intermediary_goal_then_back_to_the_goal() -> None:
    controller = v1()
    controller.act(grid_with([3, 4]), ORIGIN, AHEAD)
    subgoal = controller.subgoal
    facing = Pose2D(0.0, 0.0, subgoal_angle(ORIGIN, subgoal))
    command = controller.act(np.zeros((P, R)), facing, AHEAD)
    assert command.linear > 0 and controller.subgoal == subgoal
    arrived = Pose2D(subgoal[0], subgoal[1], facing.yaw)
    command = controller.act(np.zeros((P, R)), arrived, AHEAD)
    assert controller.subgoal is None and command.angular < 0   # turning back right to the goal


# --- version 2 -------------------------------------------------------------------------------


def test_version_two_ignores_far_obstacles_and_drives_on() -> None:
    controller = v2()
    command = controller.act(grid_with([1, 2, 3], rows=slice(12, None)), ORIGIN, AHEAD)
    assert controller.subgoal is None and command.linear == pytest.approx(0.4)


def test_version_two_passes_wide_when_both_outer_ranges_are_free() -> None:
    grid = grid_with([2, 3], rows=slice(3, None))        # centre and centre-right: go left, far
    controller = v2()
    controller.act(grid, ORIGIN, AHEAD)
    assert math.degrees(subgoal_angle(ORIGIN, controller.subgoal)) == pytest.approx(35.0)
    assert math.dist((0.0, 0.0), controller.subgoal) == pytest.approx(1.6)


def test_version_two_turns_sharply_when_an_outer_range_is_blocked() -> None:
    controller = v2()
    controller.act(grid_with([0, 1, 2], rows=slice(2, None)), ORIGIN, AHEAD)   # left blocked: go right
    assert math.degrees(subgoal_angle(ORIGIN, controller.subgoal)) == pytest.approx(-65.0)
    assert math.dist((0.0, 0.0), controller.subgoal) == pytest.approx(0.9)


def test_version_two_treats_everything_blocked_as_a_wall() -> None:
    grid = grid_with([0, 1, 2, 3, 4])
    grid[:, 4] = 0.8                                     # the right is freer
    controller = v2()
    controller.act(grid, ORIGIN, AHEAD)
    assert math.degrees(subgoal_angle(ORIGIN, controller.subgoal)) == pytest.approx(-90.0)


def test_version_two_slows_down_on_a_detour_and_replans_only_when_imminent() -> None:
    controller = v2()
    controller.subgoal = (0.0, 5.0)                      # an intermediary goal it already faces
    facing = Pose2D(0.0, 0.0, math.pi / 2)
    command = controller.act(grid_with([4], rows=slice(3, 8)), facing, AHEAD)
    assert command.linear == pytest.approx(0.2) and controller.subgoal == (0.0, 5.0)
    command = controller.act(grid_with([4], rows=slice(0, 8)), facing, AHEAD)
    assert command.linear == 0.0 and controller.subgoal != (0.0, 5.0)


def test_memory_keeps_an_obstacle_that_left_the_view_in_the_way() -> None:
    seen = grid_with([2], rows=slice(2, 4))              # 1.4 m ahead: too far for the grid alone
    without = v2()
    assert without.act(seen, ORIGIN, AHEAD).linear > 0 and without.subgoal is None
    assert without.act(np.zeros((P, R)), ORIGIN, AHEAD).linear > 0      # out of view: straight on
    remembered = memory()
    remembered.add(seen, ORIGIN)                         # an earlier grid; the view is empty now
    controller = v2(remembered)
    command = controller.act(np.zeros((P, R)), ORIGIN, AHEAD)
    # The first direction whose corridor clears the remembered point: 30 deg (15 deg still grazes it).
    assert command.linear == 0.0 and command.angular > 0
    assert math.degrees(subgoal_angle(ORIGIN, controller.subgoal)) == pytest.approx(30.0)
    assert math.dist((0.0, 0.0), controller.subgoal) == pytest.approx(1.5)


def test_memory_turns_away_from_an_obstacle_beside_the_path() -> None:
    controller = v2(memory())
    controller.act(grid_with([0], rows=slice(2, 4)), ORIGIN, AHEAD)     # left range: a point at +8 deg
    controller.act(np.zeros((P, R)), ORIGIN, AHEAD)
    assert math.degrees(subgoal_angle(ORIGIN, controller.subgoal)) < 0  # away from it, to the right


def test_memory_lets_the_robot_on_once_a_false_alarm_is_seen_free() -> None:
    remembered = memory()
    remembered.add(grid_with([2], rows=slice(2, 10)), ORIGIN)          # 1.4 m ahead: on the path checked
    assert v2(remembered).act(np.zeros((P, R)), ORIGIN, AHEAD).linear == 0.0  # seen free once: blocks
    command = v2(remembered).act(np.zeros((P, R)), ORIGIN, AHEAD)             # twice: cleared
    assert command.linear > 0 and command.angular == pytest.approx(0.0)


# --- VisBug and blind ------------------------------------------------------------------------


def visbug() -> VisBug:
    return VisBug(MOTION, threshold=0.5, rows=8, hug_rate=0.5, m_line_tolerance=0.2,
                  half_fov=math.radians(29))


def test_visbug_follows_the_boundary_and_leaves_when_the_goal_is_free() -> None:
    controller = visbug()
    assert controller.act(np.zeros((P, R)), ORIGIN, AHEAD).linear > 0          # motion to goal
    blocked = grid_with([2, 3, 4], rows=slice(0, 10))                          # obstacle ahead-right
    turn = controller.act(blocked, ORIGIN, AHEAD)
    assert turn.linear == 0.0 and turn.angular > 0                             # turn left, keep it right
    beside = Pose2D(0.0, 0.0, math.radians(60))                                # goal out of view
    hug = controller.act(np.zeros((P, R)), beside, AHEAD)
    assert hug.linear > 0 and hug.angular < 0                                  # arc back towards it
    past = Pose2D(2.0, 0.8, math.radians(-15))                                 # goal in view, closer
    leave = controller.act(np.zeros((P, R)), past, AHEAD)
    assert controller.side == 0.0 and leave.linear > 0


def test_blind_drives_into_anything() -> None:
    command = Blind(MOTION).act(np.ones((P, R)), ORIGIN, AHEAD)
    assert command.linear == pytest.approx(0.4) and command.angular == pytest.approx(0.0)


@pytest.mark.parametrize("name", ["v1", "v2", "v3", "visbug", "blind"])
def test_make_controller_builds_each_config(name: str) -> None:
    controller_cfg = compose([f"controller={'v2' if name == 'blind' else name}"]).controller
    params = {**controller_cfg, "name": name}
    controller = make_controller(params, max_linear=0.5, max_angular=1.0, half_fov=math.radians(29),
                                 layout=LAYOUT)
    assert controller.act(np.zeros((P, R)), ORIGIN, AHEAD).linear > 0
    assert (getattr(controller, "memory", None) is not None) == (name in ("v2", "v3"))


# --- laser oracle ----------------------------------------------------------------------------


def test_laser_grid_rises_at_the_row_of_the_obstacle_and_blocks_beyond() -> None:
    distances = LAYOUT.distances
    wall = [(2.0, y) for y in np.linspace(-1.5, 1.5, 301)]
    grid = laser_grid(scan_of(wall), LAYOUT, robot_radius=0.27)
    assert (grid[distances < 0.99] == 0).all()
    assert (grid[distances >= 1.01] == 1).all()


def test_laser_grid_puts_a_left_post_in_the_left_columns() -> None:
    post = [(1.5, 0.45 + dy) for dy in np.linspace(-0.05, 0.05, 11)]
    grid = laser_grid(scan_of(post), LAYOUT, robot_radius=0.27)
    assert grid[:, :2].sum() > 0 and grid[:, 3:].sum() == 0
