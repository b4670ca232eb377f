"""The acquisition controller of thesis 4.1.3-4.1.6: a state machine that finds obstacles (or empty
floor) and records straight runs from P_s to P_g (`sim.rollout.recorder` runs it in a Simulator).

`AcquisitionMachine.step` sees only an `Observation` (odometry pose, the scan's beam points, whether
the last move was refused) and returns a `MachineCommand`, so its transitions are testable without PyBullet.
A scan may be a `DeferredScan`: cast only as far as the step reads it (the search reads L_0 alone until
conditions (1)-(2) hold), so the ticks whose decision needs no beam points cast none.
Navigation runs on the odometry pose, like the real robot: P_s and P_g live in the odom frame, and
the drift is small enough (see conf/robot) that the true path stays straight within 2 cm over D.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import ClassVar, Protocol

import numpy as np

from sim.geometry import (
    Goal,
    axis_goal,
    beam_points,
    corridor_length,
    corridor_lengths,
    find_goal,
    passage_length,
    safe_passage,
    theta_alt,
    to_robot,
    to_world,
    turn_error,
    wrap_angle,
)
from sim.params import AcquisitionParams, RobotParams
from sim.types import Command, Pose2D

HEADING_GAIN = 2.0  # rad/s per rad of heading error on straight runs
LATERAL_GAIN = 1.0  # rad/s per metre off the line
ALIGN_BEFORE_DRIVE = 0.1  # rad: turn in place first when the target is further off than this
RELOCATE_HEADINGS = np.radians(np.linspace(-100.0, 100.0, 41))  # candidate escape directions
RELOCATE_MAX = 2.0  # m driven per escape
RELOCATE_MIN = 0.3  # m: a shorter escape is not worth it, keep turning
ARRIVED = 1e-3  # m of run left when the recording ends (the last step lands on P_g)


def clamp(value: float, limit: float) -> float:
    """`value` limited to [-limit, limit] (np.clip costs 15 us on scalars, this 0.2)."""
    return max(-limit, min(limit, value))


class State(IntEnum):
    """Thesis 4.1.5, Fig. 6."""

    FIND_GOAL = 0
    COMPUTE_START = 1
    DRIVE_TO_START = 2
    FACE_OBSTACLE = 3
    RECORD = 4
    TURN_AWAY = 5
    FIND_EMPTY = 6


def l0_beam(angles: np.ndarray) -> int:
    """L_0's beam: the one closest to the longitudinal axis, `angles` in the base frame."""
    return int(np.argmin(np.abs(angles)))


@dataclass(frozen=True)
class ScanView:
    """A scan as the controller needs it: beam end points in the base frame and L_0's range."""

    x: np.ndarray
    y: np.ndarray
    l0: float

    @classmethod
    def from_ranges(cls, ranges: np.ndarray, angles: np.ndarray) -> ScanView:
        """`angles` in the base frame; L_0 is the beam closest to the longitudinal axis."""
        x, y = beam_points(ranges, angles)
        return cls(x, y, float(ranges[l0_beam(angles)]))


class Scan(Protocol):
    """What the machine reads of a scan: `ScanView` or `DeferredScan`."""

    @property
    def x(self) -> np.ndarray: ...
    @property
    def y(self) -> np.ndarray: ...
    @property
    def l0(self) -> float: ...


class DeferredScan:
    """A scan due this tick, cast when first read: `l0` through `beam` (L_0's beam alone) until the
    beam points are read, `x`/`y` through `ranges` (every beam, once). Both must give the same numbers
    (`sim.simulator.PendingScan`), so what is read never depends on what was read before."""

    def __init__(self, ranges: Callable[[], np.ndarray], beam: Callable[[int], float], angles: np.ndarray,
                 l0_index: int) -> None:
        self._ranges, self._beam, self._angles, self._l0_index = ranges, beam, angles, l0_index
        self._view: ScanView | None = None
        self._l0: float | None = None

    def view(self) -> ScanView:
        if self._view is None:
            self._view = ScanView.from_ranges(self._ranges(), self._angles)
        return self._view

    @property
    def x(self) -> np.ndarray:
        return self.view().x

    @property
    def y(self) -> np.ndarray:
        return self.view().y

    @property
    def l0(self) -> float:
        if self._view is not None:
            return self._view.l0
        if self._l0 is None:
            self._l0 = self._beam(self._l0_index)
        return self._l0


@dataclass(frozen=True)
class Observation:
    time: float
    pose: Pose2D  # odometry
    scan: Scan | None = None  # None: no scan this tick
    blocked: bool = False  # the previous move was refused


@dataclass(frozen=True)
class MachineCommand(Command):
    """A velocity command with what to do with this tick's sensor data."""

    recording: bool = False  # keep this tick's sensor data
    finished: str | None = None  # the recording ends with this tick: its kind
    aborted: bool = False  # drop the recording collected so far


STOP = MachineCommand(0.0, 0.0)


@dataclass
class _Run:
    """The straight run being prepared or recorded, in the odom frame."""

    kind: str
    heading: float
    start: Pose2D | None = None
    goal: Pose2D | None = None
    length: float = 0.0


@dataclass
class AcquisitionMachine:
    """States 0-6 with their transitions; one `step` per control tick of length `dt`."""

    params: AcquisitionParams
    robot: RobotParams
    dt: float
    rng: np.random.Generator
    state: State = State.FIND_GOAL
    timeouts: Counter[int] = field(default_factory=Counter)
    recordings: int = 0
    empty_pending: bool = False
    run: _Run | None = None
    _entered: float | None = None
    _turned: float = 0.0
    _last_yaw: float = 0.0
    _target: tuple[float, float] = (0.0, 0.0)
    _relocating: bool = False
    _goal: Goal | None = None
    _turn: tuple[float, float] = (0.0, 0.0)
    _search_sign: float = 1.0  # which way states 0 and 6 rotate, drawn on entry

    def __post_init__(self) -> None:
        front_gap = self.params.safe_d - self.robot.radius  # robot front to obstacle at P_g
        if front_gap <= self.params.stop_distance:
            raise ValueError(f"safe_d {self.params.safe_d} leaves {front_gap:.2f} m before the robot's front "
                             f"at P_g; it must exceed stop_distance {self.params.stop_distance}")
        if self._empty_due():  # resumed after earlier worlds whose last recording was an n-th one
            self.empty_pending, self.state = True, State.FIND_EMPTY

    def _empty_due(self) -> bool:
        """Thesis 4.1.5: an empty run follows every `empty_every`-th recording of the run."""
        every = self.params.empty_every
        return every > 0 and self.recordings > 0 and self.recordings % every == 0

    @property
    def passage_width(self) -> float:
        """D_s = D_r + r."""
        return self.robot.diameter + self.params.margin

    @property
    def needs_scan(self) -> bool:
        """Turning away and driving to P_s need no scan: the corridor there was checked in state 0."""
        if self.state == State.DRIVE_TO_START:
            return self._relocating
        return self.state != State.TURN_AWAY

    def _enter(self, state: State, obs: Observation) -> None:
        self.state, self._entered = state, obs.time
        self._turned, self._last_yaw = 0.0, obs.pose.yaw
        if state == State.TURN_AWAY:  # eq. (5): the turn is set up in theta_alt space
            lo, hi = self.params.turn_deg
            angle = math.radians(float(self.rng.uniform(lo, hi))) * (1.0 if self.rng.random() < 0.5 else -1.0)
            start = theta_alt(wrap_angle(obs.pose.yaw))
            self._turn = (start, start + angle)
        elif state in (State.FIND_GOAL, State.FIND_EMPTY):
            # A search that always turned one way started every empty run with the obstacle just turned
            # away from at the same image edge: the right range's far rows were positive twice as often.
            self._search_sign = 1.0 if self.rng.random() < 0.5 else -1.0

    def step(self, obs: Observation) -> MachineCommand:
        """Handle one tick; instantaneous transitions are followed within the same tick."""
        if self._entered is None:
            self._enter(self.state, obs)
        for _ in range(len(State) + 1):
            command = self._timeout(obs) or self._HANDLERS[self.state](self, obs)
            if command is not None:
                return command
        raise RuntimeError(f"state machine did not settle in state {self.state!r}")

    def _timeout(self, obs: Observation) -> MachineCommand | None:
        """Every state gives up after timeout_s; a recording in progress is dropped."""
        assert self._entered is not None
        if obs.time - self._entered <= self.params.timeout_s:
            return None
        self.timeouts[int(self.state)] += 1
        aborted = self.state == State.RECORD
        nxt = State.FIND_GOAL if self.state in (State.TURN_AWAY, State.FIND_EMPTY) else State.TURN_AWAY
        self._enter(nxt, obs)
        return MachineCommand(0.0, 0.0, aborted=aborted)

    def _track_turn(self, obs: Observation) -> float:
        self._turned += abs(wrap_angle(obs.pose.yaw - self._last_yaw))
        self._last_yaw = obs.pose.yaw
        return self._turned

    def _search(self) -> MachineCommand:
        return MachineCommand(0.0, self._search_sign * self.params.turn_speed)

    def _rotate(self, error: float) -> MachineCommand:
        """Turn in place by `error` (rad), at most turn_speed; the last tick lands on it exactly."""
        return MachineCommand(0.0, clamp(error / self.dt, self.params.turn_speed))

    def _find_goal(self, obs: Observation) -> MachineCommand | None:
        """State 0: rotate until L_0 meets conditions (1)-(3); after a full turn without one, escape."""
        turned = self._track_turn(obs)
        if obs.scan is None:
            return self._search()
        scan = obs.scan
        p = self.params
        self._goal = None  # conditions (1)-(2) first: where L_0 fails them, no other beam is read
        if axis_goal(scan.l0, p.recording_distance, p.safe_d) is not None:
            self._goal = find_goal(scan.l0, scan.x, scan.y, p.recording_distance, p.safe_d,
                                   self.passage_width)
        if self._goal is not None:
            self._enter(State.COMPUTE_START, obs)
            return None
        if turned >= 2 * math.pi:
            lengths = corridor_lengths(scan.x, scan.y, self.passage_width, RELOCATE_HEADINGS)
            best = int(np.argmax(lengths))
            dist = min(float(lengths[best]) - self.robot.radius - p.safe_d, RELOCATE_MAX)
            self._turned = 0.0
            if dist >= RELOCATE_MIN:
                heading = float(RELOCATE_HEADINGS[best])
                self._target = to_world((dist * math.cos(heading), dist * math.sin(heading)), obs.pose)
                self._relocating = True
                self._enter(State.DRIVE_TO_START, obs)
                return None
        return self._search()

    def _compute_start(self, obs: Observation) -> MachineCommand | None:
        """State 1: P_s (and the first P_g) to the odom frame with eq. (4)."""
        assert self._goal is not None
        self.run = _Run("obstacle", obs.pose.yaw)
        self._target = to_world((self._goal.start, 0.0), obs.pose)
        self._relocating = False
        self._enter(State.DRIVE_TO_START, obs)
        return None

    def _front_blocked(self, scan: Scan | None) -> bool:
        """While recording: the robot's own width ahead is not clear for stop_distance beyond its front."""
        if scan is None:
            return False
        ahead = corridor_length(scan.x, scan.y, self.robot.diameter)
        return ahead < self.robot.radius + self.params.stop_distance

    def _drive_to_start(self, obs: Observation) -> MachineCommand | None:
        """State 2 (and escapes from state 0): turn towards the target, drive there, stop on it."""
        dx, dy = self._target[0] - obs.pose.x, self._target[1] - obs.pose.y
        dist = math.hypot(dx, dy)
        if dist < self.params.goal_tolerance:
            self._enter(State.FIND_GOAL if self._relocating else State.FACE_OBSTACLE, obs)
            return None
        if obs.blocked:
            self._enter(State.TURN_AWAY, obs)
            return None
        error = wrap_angle(math.atan2(dy, dx) - obs.pose.yaw)
        if abs(error) > ALIGN_BEFORE_DRIVE:
            return self._rotate(error)
        # An escape heading came from one scan; the laser's blind rear (beyond +-110 deg) leaves part of
        # a turned corridor unseen, so once facing it, each scan must confirm it again.
        needed = dist + self.robot.radius + self.params.stop_distance
        if self._relocating and obs.scan is not None and not safe_passage(
                obs.scan.x, obs.scan.y, self.passage_width, needed):
            self._relocating = False
            self._enter(State.FIND_GOAL, obs)
            return None
        w = clamp(HEADING_GAIN * error, self.params.turn_speed)
        return MachineCommand(min(self.params.speed, dist / self.dt), w)

    def _face_obstacle(self, obs: Observation) -> MachineCommand | None:
        """State 3: face the run's heading, then fix P_g = L_0 - safe_d from a fresh scan at P_s."""
        assert self.run is not None
        error = wrap_angle(self.run.heading - obs.pose.yaw)
        if abs(error) > self.params.heading_tolerance:
            return self._rotate(error)
        if obs.scan is None:
            return STOP  # wait one tick for the scan
        p, scan, run = self.params, obs.scan, self.run
        if run.kind == "obstacle":
            length = scan.l0 - p.safe_d
            ok = (abs(length - p.recording_distance) <= p.goal_slack
                  and safe_passage(scan.x, scan.y, self.passage_width,
                                   passage_length(length, scan.l0, self.passage_width)))
        else:
            length = p.recording_distance
            ok = safe_passage(scan.x, scan.y, self.passage_width, length + p.safe_d)
        if not ok:
            self._enter(State.TURN_AWAY, obs)
            return None
        run.start = Pose2D(obs.pose.x, obs.pose.y, run.heading)
        run.goal = Pose2D(*to_world((length, 0.0), run.start), run.heading)
        run.length = length
        self._enter(State.RECORD, obs)
        return None

    def _record(self, obs: Observation) -> MachineCommand | None:
        """State 4: record while driving the straight line from P_s to P_g (heading + lateral control)."""
        run, p = self.run, self.params
        assert run is not None and run.start is not None
        along, lateral = to_robot((obs.pose.x, obs.pose.y), run.start)
        remaining = run.length - along
        if remaining <= ARRIVED:
            self.recordings += 1
            if run.kind == "empty":
                self.empty_pending = False
            elif self._empty_due():
                self.empty_pending = True
            self._enter(State.TURN_AWAY, obs)
            return MachineCommand(0.0, 0.0, recording=True, finished=run.kind)
        if obs.blocked or self._front_blocked(obs.scan):
            self._enter(State.TURN_AWAY, obs)
            return MachineCommand(0.0, 0.0, aborted=True)
        error = wrap_angle(run.heading - obs.pose.yaw)
        w = clamp(HEADING_GAIN * error - LATERAL_GAIN * lateral, p.turn_speed)
        return MachineCommand(min(p.speed, remaining / self.dt), w, recording=True)

    def _turn_away(self, obs: Observation) -> MachineCommand | None:
        """State 5: turn by the random angle drawn on entry, controlled with eq. (6)/(7)."""
        error = turn_error(obs.pose.yaw, *self._turn)
        if abs(error) <= self.params.heading_tolerance:
            self._enter(State.FIND_EMPTY if self.empty_pending else State.FIND_GOAL, obs)
            return None
        return self._rotate(error)

    def _find_empty(self, obs: Observation) -> MachineCommand | None:
        """State 6: rotate until the corridor is clear for D + safe_d; after a full turn give up (-> 0)."""
        if self._track_turn(obs) >= 2 * math.pi:
            self._enter(State.FIND_GOAL, obs)
            return None
        p = self.params
        if obs.scan is not None and safe_passage(obs.scan.x, obs.scan.y, self.passage_width,
                                                 p.recording_distance + p.safe_d):
            self.run = _Run("empty", obs.pose.yaw)
            self._enter(State.FACE_OBSTACLE, obs)
            return None
        return self._search()

    _HANDLERS: ClassVar[dict[State, Callable[[AcquisitionMachine, Observation], MachineCommand | None]]] = {
        State.FIND_GOAL: _find_goal,
        State.COMPUTE_START: _compute_start,
        State.DRIVE_TO_START: _drive_to_start,
        State.FACE_OBSTACLE: _face_obstacle,
        State.RECORD: _record,
        State.TURN_AWAY: _turn_away,
        State.FIND_EMPTY: _find_empty,
    }
