"""The acquire stage's speed-ups change no recorded byte: deferred scans (L_0's beam alone while the search
needs no more), a beam cast alone, reused PyBullet clients, the occupancy map's partial passes and the
oracle's scatter give the numbers of the old path, and a tiny world's and a tiny patrol's recordings hash
as before (on reused clients when other tests ran first in the process).

The pinned digests were computed with the code of commit 0a050ff (before the speed-ups: every due scan
cast in full, the map clipped and searched whole) by `recording_digest` below, on the jobs built here.
"""

from __future__ import annotations

import hashlib
import math
import struct

import numpy as np
import pytest

from pipeline.acquire import WorldJob, plan
from pipeline.acquisition.patrol import drive_patrol, plan_patrols
from pipeline.acquisition.recording import sensor_costs
from pipeline.labelling.labels import grid_from_cfg
from pipeline.labelling.oracle import laser_grid
from pipeline.runtime.config import compose
from sim.control.occupancy import MapParams, OccupancyMap
from sim.geometry import beam_points
from sim.params import AcquisitionParams, RobotParams, WorldSpec
from sim.rollout.acquisition import DeferredScan, ScanView, l0_beam
from sim.rollout.recorder import record
from sim.simulator import Simulator
from sim.types import LaserScanData, Pose2D, Recording

# Digests of the recordings of 0a050ff (see the module docstring).
WORLD_DIGESTS = [("obstacle", "78579fb470130a78f66023c80056cbbabe21d5a90c3e6a184360e38e48a303ce"),
                 ("empty", "4418505b9cb331ec9a82795a08d9ecb56a0824f6f3dc70dca430515ea0690cbd")]
PATROL_DIGEST = "7ad436ab8607f53a30db55a224e44557563f4cee17ec68bb7d885f6c12299c83"


def recording_digest(recording: Recording) -> str:
    """sha256 of everything a bag is written from: every frame, scan and pose, stamps included."""
    h = hashlib.sha256()

    def floats(*values: float) -> None:
        h.update(struct.pack(f"<{len(values)}d", *values))

    h.update(recording.kind.encode())
    for frame in recording.camera:
        floats(frame.stamp)
        h.update(str(frame.rgb.shape).encode())
        h.update(np.ascontiguousarray(frame.rgb).tobytes())
    for scan in recording.scans:
        floats(scan.stamp, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max)
        h.update(np.asarray(scan.ranges, dtype=np.float32).tobytes())
    for series in (recording.odometry, recording.ground_truth):
        for odom in series:
            floats(odom.stamp, odom.pose.x, odom.pose.y, odom.pose.yaw, odom.linear, odom.angular)
    for pose in (recording.start, recording.goal):
        floats(pose.x, pose.y, pose.yaw)
    h.update(repr(sorted(recording.timeouts.items())).encode())
    h.update(str(recording.collisions).encode())
    return h.hexdigest()


def test_a_tiny_world_records_the_bytes_of_the_eager_path() -> None:
    # World 2 of 2-bag worlds: its second recording is an empty run (state 6), after the 5th of the family.
    job = plan(compose(["acquire.bags=6", "acquire.heldout.bags=0", "acquire.validation_family.bags=0",
                        "acquire.patrol.loops=0"]))[2]
    assert isinstance(job, WorldJob)
    robot, world = RobotParams.from_dict(job.robot), WorldSpec.from_dict(dict(job.world), seed=job.world_seed)
    with Simulator(world, robot, seed=job.world_seed) as sim:
        recordings = list(record(sim, AcquisitionParams.from_dict(job.acquisition), job.recordings,
                                 np.random.default_rng(job.world_seed), job.recorded_before))
        render_s, scan_s = sensor_costs(sim)
        times = sim.sensor_times
    assert [(r.kind, recording_digest(r)) for r in recordings] == WORLD_DIGESTS
    # The stage's yardstick is the cost of the sensor calls the recording made, with no extra call.
    assert times.renders == sum(len(r.camera) for r in recordings)
    assert times.scans >= sum(len(r.scans) for r in recordings)
    assert (render_s, scan_s) == (times.render_s / times.renders, times.scan_s / times.scans)


def test_a_tiny_patrol_records_the_bytes_of_the_old_path() -> None:
    job = next(j for j in plan_patrols(compose(["acquire.patrol.loops=1", "loop.timeout_s=40"]))
               if j.family == "dense")
    recording, _, (render_s, scan_s) = drive_patrol(job)
    assert len(recording.camera) == 200
    assert recording_digest(recording) == PATROL_DIGEST
    assert render_s > 0.0 and scan_s > 0.0


def _sim(seed: int = 3) -> Simulator:
    cfg = compose()
    return Simulator(WorldSpec.from_dict(cfg.world, seed), RobotParams.from_dict(cfg.robot), seed)


def test_a_beam_cast_alone_is_the_whole_scans_and_the_stream_moves_on_either_way() -> None:
    eager, lazy = _sim(), _sim()
    with eager, lazy:
        for turn in range(12):
            pending = lazy.pending_scan()
            beams = [0, 137, 333, len(lazy.laser_angles()) - 1]
            alone = [pending.beam(i) for i in beams]
            assert not pending.cast
            if turn % 3:  # left uncast, or cast in full after its beams: the next scans must not differ
                whole = eager.scan().ranges
            else:
                whole = pending.data().ranges
                assert np.array_equal(whole, eager.scan().ranges)
            assert alone == [float(whole[i]) for i in beams]
            for sim in (eager, lazy):
                sim.step(0.0, 1.0, 0.25)
        assert np.array_equal(lazy.scan().ranges, eager.scan().ranges)
        # A simulator that made no render yet calibrates its yardstick with calls of its own.
        fresh = _sim(4)
        with fresh:
            assert fresh.sensor_times.means() is None
            assert all(cost > 0.0 for cost in sensor_costs(fresh, calls=2))


def test_a_reused_client_renders_and_scans_as_a_new_one() -> None:
    with _sim(3) as first:
        pose = first.robot.pose
        image, ranges, client = first.camera().rgb, first.scan().ranges, first.client
    with _sim(7) as other:  # another world in between, on the client just released
        assert other.client == client
        other.camera()
    with _sim(3) as again:
        assert again.client == client and again.robot.pose == pose
        assert np.array_equal(again.camera().rgb, image) and np.array_equal(again.scan().ranges, ranges)


def test_a_deferred_scan_casts_l0_alone_until_the_points_are_read() -> None:
    angles = np.linspace(-math.radians(110), math.radians(110), 9)
    ranges = np.array([1.0, 2.0, np.inf, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0], dtype=np.float32)
    calls: list[str] = []

    def cast_all() -> np.ndarray:
        calls.append("all")
        return ranges

    def cast_beam(index: int) -> float:
        calls.append(f"beam {index}")
        return float(ranges[index])

    deferred = DeferredScan(cast_all, cast_beam, angles, l0_beam(angles))
    eager = ScanView.from_ranges(ranges, angles)
    assert deferred.l0 == eager.l0 == 5.0 and deferred.l0 == 5.0
    assert calls == ["beam 4"]
    assert np.array_equal(deferred.x, eager.x) and np.array_equal(deferred.y, eager.y)
    assert deferred.l0 == eager.l0
    assert calls == ["beam 4", "all"]


def _full_pass_add(log_odds: np.ndarray, occupancy: OccupancyMap, grid: np.ndarray, pose: Pose2D) -> None:
    """`OccupancyMap.add` as it was: the update, then the clip of every cell."""
    p = occupancy.params
    near = grid[occupancy.rows]
    rising = near > p.threshold
    first = np.where(rising.any(axis=0), rising.argmax(axis=0), len(near))
    row = np.arange(len(near))[:, None]
    hit, miss = row == first[None, :], (row < first[None, :]) & (near < p.free_level)
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    x = pose.x + c * occupancy.tip_x - s * occupancy.tip_y
    y = pose.y + s * occupancy.tip_x + c * occupancy.tip_y
    for cells, change in ((miss, -p.miss), (hit, p.hit)):
        np.add.at(log_odds, occupancy._index(x[cells], y[cells]), change)
    np.clip(log_odds, *p.bounds, out=log_odds)


@pytest.mark.parametrize("bounds", [(-2.0, 3.0), (0.6, 3.0)])  # the second leaves unseen cells occupied
def test_the_map_s_partial_passes_give_the_whole_map_s_numbers(bounds: tuple[float, float]) -> None:
    cfg = compose()
    params = MapParams.from_dict({**cfg.acquire.patrol.driver.memory, "skip_blocked_row": False,
                                  "bounds": list(bounds)})
    occupancy = OccupancyMap(grid_from_cfg(cfg), params)
    reference = np.zeros_like(occupancy.log_odds)
    rng = np.random.default_rng(5)
    for step in range(40):
        if step == 25:
            occupancy.reset()
            reference[:] = 0.0
        grid = (rng.random((len(occupancy.tip_x), 5)) < 0.3).astype(np.float32)
        grid = np.vstack([grid, np.zeros((16 - len(grid), 5), np.float32)])  # rows the map does not use
        x, y, yaw = rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), rng.uniform(-math.pi, math.pi)
        pose = Pose2D(float(x), float(y), float(yaw))
        occupancy.add(grid, pose)
        _full_pass_add(reference, occupancy, grid, pose)
        assert np.array_equal(occupancy.log_odds, reference)
        i, j = np.nonzero(reference > params.occupied)
        half = occupancy.size / 2
        expected = np.stack([(i - half + 0.5), (j - half + 0.5)], axis=1) * params.cell
        assert np.array_equal(occupancy.occupied(), expected)


def test_the_oracle_s_scatter_is_the_old_comparison() -> None:
    cfg = compose()
    grid = grid_from_cfg(cfg)
    rng = np.random.default_rng(2)
    for _ in range(20):
        ranges = rng.uniform(0.2, 6.0, 666).astype(np.float32)
        ranges[rng.random(666) < 0.3] = np.inf
        scan = LaserScanData(0.0, -math.radians(110), math.radians(220) / 665, 0.05, 10.0, ranges)
        x, y = beam_points(scan.ranges, scan.angles(), scan.range_min, scan.range_max)
        dx = x[None, :] - grid.distances[:, None]
        dy = np.broadcast_to(y[None, :], dx.shape)
        columns = np.where(np.hypot(dx, dy) <= grid.threshold, grid.columns(np.arctan2(dy, dx)), -1)
        cells = (columns[..., None] == np.arange(grid.ranges)).any(axis=1)
        first_block = x[(np.abs(y) < 0.27) & (x > 0)].min(initial=np.inf) - 0.27
        cells[grid.distances >= first_block] = True
        assert np.array_equal(laser_grid(scan, grid, 0.27), cells.astype(np.float32))
