"""The occupancy map built from obstacle grids: where a rising row puts the obstacle, what clears it,
which paths it blocks; and version 3, the controller that steers on it."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from pipeline.labelling.oracle import laser_grid
from pipeline.runtime.config import compose
from sim.control.controllers import for_camera, make_controller, make_memory
from sim.control.mapped import VersionThree
from sim.control.motion import Motion
from sim.control.occupancy import MapParams, OccupancyMap
from sim.grid import LabelGrid
from sim.types import Pose2D
from testing.scans import scan_of

P, R = 16, 5
LAYOUT = LabelGrid.from_settings(3.0, P, "linear", math.radians(58), R, 1.0)
PARAMS = MapParams(threshold=0.35, free_level=0.2, rows=(0, 10), cell=0.1, extent=24.0,
                   hit=1.0, miss=0.4, occupied=0.5, bounds=(-2.0, 3.0), clearance=0.45, berth=0.0,
                   horizon=1.5, skip_blocked_row=True)
MOTION = Motion(speed=0.4, gain=1.5, heading_gate=math.radians(25), max_linear=0.5, max_angular=1.0,
                goal_tolerance=0.3)
ORIGIN = Pose2D(0.0, 0.0, 0.0)
EMPTY = np.zeros((P, R), np.float32)


def rising(column: int, row: int) -> np.ndarray:
    """A grid whose `column` is 1 from `row` on: an obstacle entering that row's sector."""
    grid = EMPTY.copy()
    grid[row:, column] = 1.0
    return grid


def fresh(**changes: float) -> OccupancyMap:
    return OccupancyMap(LAYOUT, MapParams(**{**PARAMS.__dict__, **changes}))


def test_a_rising_row_places_the_obstacle_at_its_sector_tip_in_the_odometry_frame() -> None:
    occupancy = fresh()
    pose = Pose2D(1.0, -2.0, math.pi / 2)                # facing +y
    occupancy.add(rising(2, 5), pose)                    # centre range, d_5 = 1.0 m: tip 2.0 m ahead
    (x, y), = occupancy.occupied()
    assert x == pytest.approx(1.0, abs=0.1) and y == pytest.approx(0.0, abs=0.1)


def test_rows_past_the_rising_one_add_nothing_and_an_empty_grid_adds_no_obstacle() -> None:
    occupancy = fresh()
    occupancy.add(rising(0, 3), ORIGIN)
    assert len(occupancy.occupied()) == 1                 # only the first rising row of the column
    occupancy.reset()
    occupancy.add(EMPTY, ORIGIN)
    assert len(occupancy.occupied()) == 0


def test_a_false_alarm_clears_once_seen_free_twice() -> None:
    occupancy = fresh()
    occupancy.add(rising(2, 6), ORIGIN)                  # tip 2.2 m ahead
    occupancy.add(EMPTY, ORIGIN)                         # the same cell, seen free once
    assert len(occupancy.occupied()) == 1                # one miss does not undo one hit
    occupancy.add(EMPTY, ORIGIN)
    assert len(occupancy.occupied()) == 0
    cell = tuple(int(v / PARAMS.cell + occupancy.size / 2) for v in (2.2, 0.0))
    assert occupancy.log_odds[cell] == pytest.approx(1.0 - 2 * 0.4)
    occupancy.add(rising(2, 6) * 0.3, ORIGIN)            # between free_level and threshold: no news
    assert occupancy.log_odds[cell] == pytest.approx(1.0 - 2 * 0.4)


@pytest.mark.parametrize("skip", [True, False])
def test_a_thin_post_ahead_is_mapped_where_it_stands_not_as_a_wall_behind_it(skip: bool) -> None:
    post = [(2.0 + 0.04 * math.cos(a), 0.04 * math.sin(a)) for a in np.linspace(-math.pi, math.pi, 73)]
    grid = laser_grid(scan_of(post), LAYOUT, robot_radius=0.27)
    occupancy = fresh(skip_blocked_row=skip)
    occupancy.add(grid, ORIGIN)
    cells = occupancy.occupied()
    # The oracle blocks every range from 1.73 m on (the robot would touch the post there): the outer
    # ranges rise only at that row; their tips lie 0.7 m past the post and 0.39 m beside it.
    assert np.hypot(cells[:, 0] - 2.0, cells[:, 1]).min() < 0.1     # the centre range saw the post
    assert (np.abs(cells[:, 1]).max() < 0.3) == skip


def test_a_wide_wall_rising_in_every_range_at_once_is_mapped_in_every_range() -> None:
    wall = [(2.0, y) for y in np.linspace(-1.5, 1.5, 301)]
    occupancy = fresh()
    occupancy.add(laser_grid(scan_of(wall), LAYOUT, robot_radius=0.27), ORIGIN)
    cells = occupancy.occupied()
    assert len(cells) == R                                # one tip per range, none dropped
    assert np.abs(cells[:, 0] - 2.0).max() < 0.3


def test_points_outside_the_map_are_dropped() -> None:
    occupancy = fresh(extent=2.0)
    occupancy.add(rising(2, 8), ORIGIN)                  # 2.6 m ahead, the map reaches 1 m
    assert len(occupancy.occupied()) == 0


def test_blocked_checks_the_corridor_of_each_direction() -> None:
    occupancy = fresh()
    occupancy.add(rising(2, 0), ORIGIN)                  # 1.0 m straight ahead
    blocked = occupancy.blocked(ORIGIN, np.radians([0.0, 20.0, 40.0, 180.0]), 1.5)
    assert blocked.tolist() == [True, True, False, False]   # 20 deg passes 0.34 m from it: inside 0.45
    assert not occupancy.blocked(ORIGIN, np.zeros(1), 0.9)[0]  # the path ends before it


@pytest.mark.parametrize(("side", "expected_deg"), [(0.0, 30.0), (1.0, 30.0), (-1.0, -30.0)])
def test_free_direction_turns_on_the_side_asked_first(side: float, expected_deg: float) -> None:
    occupancy = fresh()
    occupancy.add(rising(2, 0), ORIGIN)
    angle = occupancy.free_direction(ORIGIN, 0.0, 1.5, side, math.radians(10))
    assert math.degrees(angle) == pytest.approx(expected_deg)


def surrounded(occupancy: OccupancyMap) -> OccupancyMap:
    """An obstacle 1 m away in each of the four directions."""
    for quarter in range(4):
        occupancy.add(rising(2, 0), Pose2D(0.0, 0.0, quarter * math.pi / 2))
    return occupancy


def test_free_direction_is_none_when_hemmed_in() -> None:
    occupancy = surrounded(fresh(clearance=5.0))
    assert occupancy.free_direction(ORIGIN, 0.0, 1.5, 0.0, math.radians(10)) is None


def version_three(berth_detour_deg: float = 0.0, **changes: float) -> VersionThree:
    return VersionThree(MOTION, fresh(**changes), slow_speed=0.2, turn_step_deg=10.0, recovery_steps=100,
                        progress=0.3, berth_detour_deg=berth_detour_deg)


def test_version_three_goes_straight_on_an_empty_map() -> None:
    command = version_three().act(EMPTY, ORIGIN, (5.0, 0.0))
    assert command.linear == pytest.approx(0.4) and command.angular == pytest.approx(0.0)


def test_version_three_keeps_an_obstacle_that_left_the_view_in_the_way() -> None:
    controller = version_three()
    controller.act(rising(2, 0), ORIGIN, (5.0, 0.0))     # seen 1 m ahead
    turned = Pose2D(0.0, 0.0, math.radians(30))          # facing past it: the view is empty
    command = controller.act(EMPTY, turned, (5.0, 0.0))
    # The goal direction is still blocked: it drives on along the first free direction, 30 deg left.
    assert controller.side == 1.0
    assert command.linear == pytest.approx(0.4) and command.angular == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize(("side", "expected_sign"), [(0.0, -1.0), (1.0, 1.0)])
def test_version_three_holds_the_side_of_the_detour_under_way(side: float, expected_sign: float) -> None:
    controller = version_three()
    controller.act(rising(1, 0), ORIGIN, (5.0, 0.0))     # just left of the path: right is shorter
    controller.side = side
    controller.act(EMPTY, ORIGIN, (5.0, 0.0))
    assert controller.side == expected_sign


def seen_beside_the_path(occupancy: OccupancyMap, *lateral: float) -> None:
    """Obstacles 1 m ahead of the origin, `lateral` m to its left: each seen straight ahead from beside it."""
    for y in lateral:
        occupancy.add(rising(2, 0), Pose2D(0.0, y, 0.0))


def test_version_three_passes_wide_of_an_obstacle_where_the_detour_allows() -> None:
    """An obstacle 0.65 m left of the goal line: straight on keeps the least clearance (0.45 m); with a
    0.3 m berth and 30 degrees to spend the robot turns right, to a path that keeps 0.75 m."""
    least, wide = version_three(), version_three(berth=0.3, berth_detour_deg=30.0)
    for controller in (least, wide):
        seen_beside_the_path(controller.memory, 0.62)
    assert least.direction(ORIGIN, 0.0, 1.5) == pytest.approx(0.0)
    turned = wide.direction(ORIGIN, 0.0, 1.5)
    assert turned is not None and math.radians(-30) <= turned < 0
    memory = wide.memory
    assert not memory.blocked(ORIGIN, np.array([turned]), 1.5, 0.75)[0]
    assert memory.blocked(ORIGIN, np.zeros(1), 1.5, 0.75)[0]


def test_version_three_still_takes_a_gap_that_only_the_least_clearance_passes() -> None:
    """Obstacles 0.65 m either side of the goal line: the wider berth is found only some 80 degrees off,
    beyond the 30 to spend, so the robot keeps to the gap."""
    controller = version_three(berth=0.3, berth_detour_deg=30.0)
    seen_beside_the_path(controller.memory, 0.62, -0.62)
    wide = controller.memory.free_direction(ORIGIN, 0.0, 1.5, 0.0, controller.turn_step, 0.75)
    assert wide is not None and abs(wide) > math.radians(60)
    assert controller.direction(ORIGIN, 0.0, 1.5) == pytest.approx(0.0)


def test_version_three_turns_in_place_when_hemmed_in() -> None:
    controller = version_three(clearance=5.0)
    surrounded(controller.memory)
    command = controller.act(EMPTY, ORIGIN, (5.0, 0.0))
    assert command.linear == 0.0 and command.angular == pytest.approx(1.0)


def test_version_three_slows_down_while_something_lies_ahead() -> None:
    controller = version_three()
    controller.act(rising(2, 2), ORIGIN, (5.0, 0.0))     # 1.4 m ahead: a 20 deg detour passes it
    command = controller.act(EMPTY, ORIGIN, (5.0, 0.0))
    assert command.linear == pytest.approx(0.2 * (1 - 20 / 25))   # slow speed, eq. 11 heading gate


def test_the_config_builds_the_map_and_version_three() -> None:
    params = dict(compose(["controller=v3"]).controller)
    controller = make_controller(params, max_linear=0.5, max_angular=1.0, half_fov=math.radians(29),
                                 layout=LAYOUT)
    assert isinstance(controller, VersionThree)
    assert make_memory({**params["memory"], "enabled": False}, LAYOUT) is None
    with pytest.raises(ValueError, match=r"memory\.enabled"):
        make_controller({**params, "memory": {**params["memory"], "enabled": False}}, 0.5, 1.0, 0.5, LAYOUT)


def test_camera_grids_keep_a_wider_berth_than_the_laser_grid() -> None:
    """One obstacle 1 m ahead: the camera's map (clearance widened by `camera_margin`) must turn further
    away from it than the laser's before a path is free; the config it came from is left as it was."""
    params = dict(compose(["controller=v3", "controller.memory.camera_margin=0.2",
                           "controller.memory.camera_berth=0.15"]).controller)
    before = copy.deepcopy(params)
    laser_clearance = float(params["memory"]["clearance"])
    turns = {}
    for sensor, config in (("laser", params), ("camera", for_camera(params))):
        controller = make_controller(config, max_linear=0.5, max_angular=1.0, half_fov=math.radians(29),
                                     layout=LAYOUT)
        assert isinstance(controller, VersionThree)
        controller.memory.add(rising(2, 0), ORIGIN)
        turns[sensor] = controller.memory.free_direction(ORIGIN, 0.0, 1.5, 1.0, math.radians(5))
        widened = laser_clearance + (0.2 if sensor == "camera" else 0.0)
        assert controller.memory.params.clearance == pytest.approx(widened)
        assert controller.memory.params.berth == pytest.approx(0.15 if sensor == "camera" else 0.0)
    assert turns["camera"] > turns["laser"] > 0
    assert params == before
    no_margin = dict(compose(["controller=v3", "controller.memory.camera_margin=0",
                              "controller.memory.camera_berth=0"]).controller)
    assert for_camera(no_margin) == no_margin


def test_version_three_clears_its_map_when_stuck_and_not_while_it_progresses() -> None:
    controller = VersionThree(MOTION, fresh(clearance=5.0), slow_speed=0.2, turn_step_deg=10.0,
                              recovery_steps=3, progress=0.3)
    surrounded(controller.memory)                          # walled in by (false) alarms
    for _ in range(3):
        assert controller.act(EMPTY, ORIGIN, (5.0, 0.0)).linear == 0.0
    assert controller.act(EMPTY, ORIGIN, (5.0, 0.0)).linear > 0   # the fourth step without progress
    moving = version_three()
    moving.recovery_steps = 3
    moving.act(rising(2, 2), ORIGIN, (5.0, 0.0))
    for step in range(1, 5):                               # 0.4 m closer each step: never stalled
        moving.act(EMPTY, Pose2D(0.4 * step, 0.0, 0.0), (5.0, 0.0))
    assert len(moving.memory.occupied()) == 1
