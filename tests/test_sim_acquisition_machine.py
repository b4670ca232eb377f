"""State transitions of the acquisition machine on scripted sensor input (no PyBullet).

A tiny analytic world (circular posts in a square arena, perfect odometry) feeds the machine
the scans it would see, and integrates its commands exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from pipeline.runtime.config import compose
from sim.params import AcquisitionParams, RobotParams
from sim.robot import arc
from sim.rollout.acquisition import AcquisitionMachine, MachineCommand, Observation, ScanView, State
from sim.types import Pose2D

DT = 0.05
ANGLES = np.linspace(-math.radians(110), math.radians(110), 666)
CFG = compose()
PARAMS = AcquisitionParams.from_dict(CFG.acquire)
ROBOT = RobotParams.from_dict(CFG.robot)


@dataclass
class ToyWorld:
    """Posts (x, y, r) inside the square |x|, |y| <= half; scans are exact ray intersections."""

    posts: list[tuple[float, float, float]]
    half: float = 10.0
    pose: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    time: float = 0.0
    log: list[tuple[State, MachineCommand, Pose2D]] = field(default_factory=list)

    def scan(self) -> ScanView:
        a = ANGLES + self.pose.yaw
        dx, dy = np.cos(a), np.sin(a)
        with np.errstate(divide="ignore"):
            tx = np.where(dx > 0, (self.half - self.pose.x) / dx, (-self.half - self.pose.x) / dx)
            ty = np.where(dy > 0, (self.half - self.pose.y) / dy, (-self.half - self.pose.y) / dy)
        ranges = np.minimum(np.abs(tx), np.abs(ty))
        for cx, cy, r in self.posts:
            ox, oy = self.pose.x - cx, self.pose.y - cy
            b = ox * dx + oy * dy
            disc = b * b - (ox * ox + oy * oy - r * r)
            t = -b - np.sqrt(np.maximum(disc, 0.0))
            ranges = np.where((disc > 0) & (t > 0), np.minimum(ranges, t), ranges)
        ranges = np.where(ranges <= 10.0, ranges, np.inf).astype(np.float32)
        return ScanView.from_ranges(ranges, ANGLES)

    def run(self, machine: AcquisitionMachine, until: State | None = None, finished: int = 1,
            max_s: float = 200.0) -> list[list[Pose2D]]:
        """Tick until `finished` recordings ended (or `until` is entered); the recorded paths."""
        paths: list[list[Pose2D]] = []
        path: list[Pose2D] = []
        tick = 0
        while self.time < max_s:
            scan = self.scan() if tick % 2 == 0 and machine.needs_scan else None
            command = machine.step(Observation(self.time, self.pose, scan))
            self.log.append((machine.state, command, self.pose))
            if command.recording:
                path.append(self.pose)
            if command.aborted:
                path = []
            if command.finished:
                paths.append(path)
                path = []
                if len(paths) == finished:
                    return paths
            if until is not None and machine.state == until:
                return paths
            self.pose = arc(self.pose, command.linear, command.angular, DT)
            self.time += DT
            tick += 1
        raise AssertionError(f"no result within {max_s} s; state {machine.state!r}")


def machine(params: AcquisitionParams = PARAMS, seed: int = 0) -> AcquisitionMachine:
    return AcquisitionMachine(params, ROBOT, DT, np.random.default_rng(seed))


def test_obstacle_ahead_gives_states_0_to_5_and_a_run_from_ps_to_pg() -> None:
    world = ToyWorld([(6.0, 0.0, 0.3)])
    m = machine()
    (path,) = world.run(m)
    visited = [s for i, (s, _, _) in enumerate(world.log) if i == 0 or world.log[i - 1][0] != s]
    assert visited[:4] == [State.DRIVE_TO_START, State.FACE_OBSTACLE, State.RECORD, State.TURN_AWAY]
    l0 = 5.7
    p_s = l0 - PARAMS.safe_d - PARAMS.recording_distance
    assert path[0].x == pytest.approx(p_s, abs=PARAMS.goal_tolerance)
    assert path[-1].x == pytest.approx(l0 - PARAMS.safe_d, abs=0.01)
    assert max(abs(p.y) for p in path) < 1e-6
    assert all(s == State.RECORD or c.finished for s, c, _ in world.log if c.recording)
    assert len(path) == pytest.approx(PARAMS.recording_distance / PARAMS.speed / DT, abs=2)


def test_state0_keeps_rotating_while_conditions_fail() -> None:
    world = ToyWorld([(2.0, 0.0, 0.3)])  # L_0 = 1.7 m: condition (1) fails
    m = machine()
    scan = world.scan()
    command = m.step(Observation(0.0, world.pose, scan))
    assert m.state == State.FIND_GOAL
    assert command.linear == 0.0 and abs(command.angular) == PARAMS.turn_speed


def test_state0_searches_both_ways_across_seeds() -> None:
    # Always turning one way put the obstacle of every empty run at the same image edge.
    world = ToyWorld([(2.0, 0.0, 0.3)])
    signs = {math.copysign(1.0, machine(seed=seed).step(Observation(0.0, world.pose, world.scan())).angular)
             for seed in range(12)}
    assert signs == {1.0, -1.0}


def test_state0_timeout_when_boxed_in() -> None:
    angles = np.linspace(0, 2 * math.pi, 12, endpoint=False)
    ring = [(math.cos(a), math.sin(a), 0.3) for a in angles]
    world = ToyWorld(ring)
    m = machine(replace(PARAMS, timeout_s=5.0))
    world.run(m, until=State.TURN_AWAY, max_s=6.0)
    assert m.timeouts[State.FIND_GOAL] == 1
    assert all(c.linear == 0.0 for _, c, _ in world.log)  # never drove into the ring


def test_goal_that_moved_is_rejected_in_state3() -> None:
    world = ToyWorld([(6.0, 0.0, 0.3)])
    m = machine()
    world.run(m, until=State.DRIVE_TO_START)
    world.posts = [(7.5, 0.0, 0.3)]  # P_g = L_0 - safe_d is now 1.5 m off D: beyond goal_slack
    world.run(m, until=State.TURN_AWAY)
    assert not any(c.recording for _, c, _ in world.log)
    assert State.FACE_OBSTACLE in {s for s, _, _ in world.log}


def test_turn_away_angle_within_turn_deg() -> None:
    world = ToyWorld([(6.0, 0.0, 0.3)])
    m = machine()
    world.run(m)  # ends on the tick that enters state 5
    yaw0 = world.pose.yaw
    world.run(m, until=State.FIND_GOAL)
    turned = math.degrees(abs(world.pose.yaw - yaw0))
    lo, hi = PARAMS.turn_deg
    assert lo - 1.0 <= turned <= hi + 1.0


def test_every_nth_recording_is_followed_by_an_empty_run() -> None:
    world = ToyWorld([(6.0, 0.0, 0.3)], half=30.0)  # walls out of range: plenty of empty floor
    m = machine(replace(PARAMS, empty_every=1))
    world.run(m)
    assert m.empty_pending
    world.run(m, until=State.FIND_EMPTY)
    (path,) = world.run(m)
    kinds = [c.finished for _, c, _ in world.log if c.finished]
    assert kinds == ["obstacle", "empty"]
    assert math.dist((path[0].x, path[0].y), (path[-1].x, path[-1].y)) == pytest.approx(
        PARAMS.recording_distance, abs=0.03)
    assert not m.empty_pending


def test_safe_d_must_leave_room_before_the_robot_front() -> None:
    with pytest.raises(ValueError, match="safe_d"):
        machine(replace(PARAMS, safe_d=ROBOT.radius + 0.01))


def test_blocked_move_aborts_the_recording() -> None:
    world = ToyWorld([(6.0, 0.0, 0.3)])
    m = machine()
    world.run(m, until=State.RECORD)
    command = m.step(Observation(world.time, world.pose, None, blocked=True))
    assert command.aborted and not command.recording
    assert m.state == State.TURN_AWAY
