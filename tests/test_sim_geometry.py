"""Eq. (4)-(7) and conditions (1)-(3) on hand-made numbers and scans."""

import math

import numpy as np
import pytest

from sim.geometry import (
    beam_points,
    corridor_lengths,
    find_goal,
    safe_passage,
    theta_alt,
    to_robot,
    to_world,
    turn_error,
    wrap_angle,
)
from sim.types import Pose2D

D, SAFE_D, D_S = 3.0, 0.45, 0.84


def scan_of_points(points: list[tuple[float, float]], beams: int = 666) -> tuple[np.ndarray, np.ndarray]:
    """Beam points (x, y) as find_goal sees them, plus a far wall-less background (no returns)."""
    angles = np.linspace(-math.radians(110), math.radians(110), beams)
    ranges = np.full(beams, np.inf, np.float32)
    for x, y in points:
        i = int(np.argmin(np.abs(angles - math.atan2(y, x))))
        ranges[i] = math.hypot(x, y)
    return beam_points(ranges, angles)


def test_eq4_rotates_then_translates() -> None:
    pose = Pose2D(1.0, 2.0, math.pi / 2)
    assert to_world((1.0, 0.0), pose) == pytest.approx((1.0, 3.0))
    assert to_world((0.0, 1.0), pose) == pytest.approx((0.0, 2.0))
    assert to_robot(to_world((0.7, -0.3), pose), pose) == pytest.approx((0.7, -0.3))


def test_theta_alt_eq5_maps_to_0_2pi() -> None:
    assert theta_alt(-math.pi / 2) == pytest.approx(3 * math.pi / 2)
    assert theta_alt(math.pi / 3) == pytest.approx(math.pi / 3)
    assert theta_alt(-math.pi) == pytest.approx(math.pi)


def test_turn_error_eq6_without_flip() -> None:
    # pi/2 -> pi: plain difference (eq. 6)
    assert turn_error(3 * math.pi / 4, math.pi / 2, math.pi) == pytest.approx(math.pi / 4)


def test_turn_error_eq7_thesis_example_through_the_flip() -> None:
    # Fig. 7: start 3 pi / 2, goal 5 pi / 2 (a half turn counter-clockwise through 2 pi).
    start, goal = 3 * math.pi / 2, 5 * math.pi / 2
    assert turn_error(wrap_angle(7 * math.pi / 4), start, goal) == pytest.approx(3 * math.pi / 4)
    # after the flip theta_alt reads pi / 4: eq. (7) lower case, goal - (2 pi + theta_alt)
    assert turn_error(math.pi / 4, start, goal) == pytest.approx(math.pi / 4)
    assert turn_error(math.pi / 2, start, goal) == pytest.approx(0.0, abs=1e-12)


def test_turn_error_clockwise_through_zero_and_small_overshoot() -> None:
    start = theta_alt(0.2)
    goal = start - math.radians(100)  # ends near -1.55 rad, below 0 in theta_alt space
    assert turn_error(-0.5, start, goal) == pytest.approx(goal - (-0.5))
    assert turn_error(0.25, start, goal) == pytest.approx(goal - 0.25)  # a bit backwards: no flip
    assert turn_error(goal - 0.05, start, goal) == pytest.approx(0.05)  # overshoot: small, sign right


def test_safe_passage_condition3_only_counts_points_inside_the_corridor() -> None:
    x, y = scan_of_points([(2.0, 0.5), (2.0, -0.5), (5.0, 0.0)])  # posts beside the corridor, obstacle ahead
    assert safe_passage(x, y, D_S, 4.5)
    assert not safe_passage(x, y, D_S, 5.5)
    x, y = scan_of_points([(2.0, 0.3), (5.0, 0.0)])  # a post 0.3 m off axis: inside D_s / 2 = 0.42
    assert not safe_passage(x, y, D_S, 4.5)


def test_find_goal_conditions_1_to_3() -> None:
    x, y = scan_of_points([(5.0, 0.0)])
    goal = find_goal(5.0, x, y, D, SAFE_D, D_S)
    assert goal is not None
    assert goal.goal == pytest.approx(5.0 - SAFE_D)
    assert goal.start == pytest.approx(5.0 - SAFE_D - D)
    x, y = scan_of_points([(3.2, 0.0)])
    assert find_goal(3.2, x, y, D, SAFE_D, D_S) is None  # (1): P_s would be behind the robot
    assert find_goal(math.inf, *scan_of_points([]), D, SAFE_D, D_S) is None  # no return on L_0
    x, y = scan_of_points([(5.0, 0.0), (3.0, -0.35)])
    assert find_goal(5.0, x, y, D, SAFE_D, D_S) is None  # (3): something in the corridor before P_g


def test_find_goal_with_safe_d_below_half_the_passage() -> None:
    # Thesis batch 3 ran safe_d = 0.35 < D_s / 2: the obstacle at L_0 must not block its own goal.
    x, y = scan_of_points([(5.0, 0.0), (5.02, 0.2), (5.02, -0.2)])
    goal = find_goal(5.0, x, y, D, 0.35, D_S)
    assert goal is not None and goal.goal == pytest.approx(4.65)
    x, y = scan_of_points([(5.0, 0.0), (4.9, 0.3)])  # in the corridor, 0.1 m before L_0
    assert find_goal(5.0, x, y, D, 0.35, D_S) is None


def test_corridor_lengths_turned_corridors() -> None:
    x, y = scan_of_points([(0.0, 2.0), (3.0, 0.0)])
    lengths = corridor_lengths(x, y, D_S, np.array([0.0, math.pi / 2, -math.pi / 2]))
    assert lengths[0] == pytest.approx(3.0, abs=0.02)
    assert lengths[1] == pytest.approx(2.0, abs=0.02)
    assert lengths[2] == math.inf
