"""`record`: the acquisition state machine (`sim.rollout.acquisition`) run in a Simulator, each finished
straight run yielded as a `Recording` with its sensor streams."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from sim.geometry import to_robot, to_world, wrap_angle
from sim.params import AcquisitionParams
from sim.rollout.acquisition import AcquisitionMachine, DeferredScan, Observation, l0_beam
from sim.simulator import Simulator
from sim.types import CameraFrame, LaserScanData, OdometryData, Pose2D, Recording

STALL_TIMEOUTS = 10  # record() gives up after this many timeout_s without a finished recording


class AcquisitionStalled(RuntimeError):
    """`record` found no recording for STALL_TIMEOUTS state timeouts in a row."""


def _to_world_pose(pose: Pose2D, odom: Pose2D, truth: Pose2D) -> Pose2D:
    """An odom-frame pose in the world frame, through the odom -> world offset at (odom, truth)."""
    x, y = to_world(to_robot((pose.x, pose.y), odom), truth)
    return Pose2D(x, y, wrap_angle(pose.yaw - odom.yaw + truth.yaw))


@dataclass
class _Buffer:
    """Sensor data of the recording in progress; `offset` = (odom, truth) at its first tick."""

    offset: tuple[Pose2D, Pose2D]
    collisions: int
    camera: list[CameraFrame] = field(default_factory=list)
    scans: list[LaserScanData] = field(default_factory=list)
    odometry: list[OdometryData] = field(default_factory=list)
    ground_truth: list[OdometryData] = field(default_factory=list)


def record(sim: Simulator, params: AcquisitionParams, n_recordings: int,
           rng: np.random.Generator, recorded_before: int = 0) -> Iterator[Recording]:
    """Run the state machine in `sim` and yield each finished recording, `n_recordings` in all.

    `recorded_before` counts the recordings of the worlds before this one, so that every
    `empty_every`-th recording of the whole run is followed by an empty run (state 6), however few
    recordings each world gets: counting per world, worlds of fewer than `empty_every` never had one.
    An empty run due after a world's last recording opens the next world.

    Control ticks at the odometry rate; scans at the laser rate when the state needs one, camera
    frames at the camera rate and only while recording (state 4). A scan is cast as far as the machine
    reads it or the recording keeps it (`DeferredScan`): the search mostly needs L_0's beam alone.
    """
    robot = sim.params
    dt = 1.0 / robot.odometry.rate_hz
    camera_every = max(1, round(robot.odometry.rate_hz / robot.camera.rate_hz))
    scan_every = max(1, round(robot.odometry.rate_hz / robot.laser.rate_hz))
    machine = AcquisitionMachine(params, robot, dt, rng, recordings=recorded_before)
    angles = sim.laser_angles() + robot.laser.mount_yaw  # base frame
    l0_index = l0_beam(angles)
    buffer: _Buffer | None = None
    blocked, tick, done, last_done = False, 0, 0, sim.time
    while done < n_recordings:
        odom = sim.odometry()
        scan = sim.pending_scan() if tick % scan_every == 0 and machine.needs_scan else None
        view = None if scan is None else DeferredScan(scan.ranges, scan.beam, angles, l0_index)
        command = machine.step(Observation(sim.time, odom.pose, view, blocked))
        if command.recording:
            truth = sim.ground_truth()
            if buffer is None:
                buffer = _Buffer((odom.pose, truth.pose), sim.collisions)
            buffer.odometry.append(odom)
            buffer.ground_truth.append(truth)
            if scan is not None:
                buffer.scans.append(scan.data())
            if tick % camera_every == 0:
                buffer.camera.append(sim.camera())
        if command.aborted:
            buffer = None
        if command.finished is not None and buffer is not None:
            run = machine.run
            assert run is not None and run.start is not None and run.goal is not None
            yield Recording(command.finished, buffer.camera, buffer.scans, buffer.odometry,
                            buffer.ground_truth, _to_world_pose(run.start, *buffer.offset),
                            _to_world_pose(run.goal, *buffer.offset), dict(machine.timeouts),
                            sim.collisions - buffer.collisions)
            machine.timeouts.clear()
            buffer, done, last_done = None, done + 1, sim.time
        if sim.time - last_done > STALL_TIMEOUTS * params.timeout_s:
            raise AcquisitionStalled(f"no recording in {sim.time - last_done:.0f} simulated s "
                                     f"(state {machine.state.name}, world seed {sim.world.spec.seed})")
        blocked = sim.step(command.linear, command.angular, dt)
        tick += 1
