"""Labels (thesis 4.2.1-4.2.3): the numpy building blocks, and a synthetic bag whose labels and mask
were worked out by hand."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pipeline.bags.reader import BagContents, read_bag
from pipeline.extraction.labelling import label_bag
from pipeline.extraction.settings import ExtractSettings
from pipeline.labelling.labels import (
    Tolerances,
    forward_progress,
    match_distances,
    obstacle_table,
    within_recording,
)
from sim.grid import beam_columns, label_distances, range_edges
from testing.bags import Wall, robot_names

TOLERANCES = Tolerances(forward=0.03, lateral=0.15, heading=math.radians(10))


def test_distances_linear_is_eq_8_and_dense_near_packs_the_near_field() -> None:
    np.testing.assert_allclose(label_distances(4.0, 3), [0.0, 2.0, 4.0])
    dense = label_distances(4.0, 5, "dense_near")
    np.testing.assert_allclose(dense, [0.0, 0.25, 1.0, 2.25, 4.0])
    with pytest.raises(ValueError, match="spacing"):
        label_distances(4.0, 5, "log")


def test_column_zero_is_the_leftmost_range() -> None:
    edges = range_edges(math.radians(60), 2)
    np.testing.assert_allclose(edges, np.radians([30, 0, -30]))
    angles = np.radians([29.0, 1.0, -1.0, -29.0, 31.0, -31.0])  # positive = left (ROS)
    np.testing.assert_array_equal(beam_columns(angles, edges), [0, 0, 1, 1, -1, -1])


def test_obstacle_table_reads_the_laser_as_rep_117_says() -> None:
    # -inf: an obstacle closer than range_min; +inf: no return (free); NaN and readings outside
    # [range_min, range_max] are invalid: no evidence either way (tests/test_invalid_beams.py has more).
    angles = np.radians([20.0, 10.0, -10.0, -20.0])
    edges = range_edges(math.radians(60), 2)
    ranges = np.array([
        [0.5, np.inf, np.inf, np.inf],    # left hit, right free
        [np.nan, np.inf, 0.01, 12.0],     # left half valid (free); right: below min, above max: unknown
        [2.0, 2.0, 0.9, 5.0],             # right hit, left beyond the threshold
        [-np.inf, np.nan, np.nan, -np.inf],  # closer than range_min: obstacles, whatever else reads
    ], dtype=np.float32)
    table = obstacle_table(ranges, angles, edges, threshold=1.0, range_min=0.05, range_max=10.0,
                           min_valid_fraction=0.5)
    np.testing.assert_array_equal(table.obstacle, [[1, 0], [0, 0], [0, 1], [1, 1]])
    np.testing.assert_array_equal(table.known, [[True, True], [True, False], [True, True], [True, True]])


def test_match_copes_with_reversing_odometry() -> None:
    # The robot drives 0 -> 0.4 m, backs up to 0.2 m, then drives on to 1.0 m (10 cm steps).
    x = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.3, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    pose = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    progress = forward_progress(pose)
    np.testing.assert_allclose(progress, x)
    anchors = np.array([0, 6])
    index, valid = match_distances(pose[anchors], progress[anchors], anchors, pose, progress,
                                   np.array([0.0, 0.1, 0.3, 0.6]), TOLERANCES)
    # Anchor 0: 0.3 m ahead is row 7, the last time the robot gets there (row 3 before backing up
    # is as good a place). Anchor 6 (x = 0.2, after backing up) searches only rows 6 on: 0.1 m ahead
    # is row 7, which a running maximum of the progress (0.4 there) would have missed.
    np.testing.assert_array_equal(index, [[0, 1, 7, 10], [6, 7, 9, 12]])
    assert valid.all()


def test_match_rejects_samples_turned_beyond_the_heading_tolerance() -> None:
    pose = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, math.radians(5)], [1.0, 0.0, math.radians(30)]])
    progress = forward_progress(pose)
    _, valid = match_distances(pose[:1], progress[:1], np.array([0]), pose, progress,
                               np.array([0.0, 0.5, 1.0]), TOLERANCES)
    np.testing.assert_array_equal(valid, [[True, True, False]])


def expected_by_hand(frames: int, drifted: set[int], missing_scan: int) -> tuple[np.ndarray, np.ndarray]:
    """The geometry of `test_labels_and_mask_of_a_bag_equal_the_hand_computation`, worked out:

    frames and scans every 5 cm (0.5 m/s, 10 Hz) -> distance d_k = 0.5 k m is exactly 10 k samples
    ahead: sample j = i + 10 k. A sample is valid when it exists (j < frames, j is not the missing
    scan) and is not pushed sideways relative to the anchor (drifted anchors see undrifted samples
    0.3 m to the side, beyond the 0.15 m lateral tolerance, and vice versa). A sample past the end
    of the run is off by >= 5 cm > the 3 cm forward tolerance. The wall at x = 2.01 m spans y = 0..1
    m, all left of the robot: the left range (column 0) reads <= 1 m from x >= 1.05 m (j >= 21); the
    right range never sees it. Frame `missing_scan` has no scan within the sync tolerance: dropped.
    """
    anchors = [i for i in range(frames) if i != missing_scan]
    labels = np.zeros((len(anchors), 3, 2), dtype=np.uint8)
    mask = np.zeros((len(anchors), 3, 2), dtype=bool)
    for row, i in enumerate(anchors):
        for k in range(3):
            j = i + 10 * k
            if j < frames and j != missing_scan and (i in drifted) == (j in drifted):
                mask[row, k, :] = True
                labels[row, k, 0] = j >= 21
    return labels, mask


def test_within_recording_separates_the_end_of_a_run_from_unplaced_samples() -> None:
    # A 1 m run sampled every 0.1 m, with a jitter back at the end; distances 0, 0.5 and 1 m.
    progress = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 0.98])
    anchors = np.array([0, 5, 9])
    reach = within_recording(progress[anchors], anchors, progress, np.array([0.0, 0.5, 1.0]), 0.03)
    np.testing.assert_array_equal(reach, [[True, True, True],     # from 0: the run goes on 1 m
                                          [True, True, False],    # from 0.5: 0.5 m left
                                          [True, False, False]])  # from 0.9: only 0.1 m left


def test_labels_and_mask_of_a_bag_equal_the_hand_computation(make_bag: Callable[..., Path]) -> None:
    drifted = {25, 26}
    bag = make_bag("straight", frames=40, wall=Wall(2.01, 0.0, 1.0), mount_yaw=0.3,
                   drift=dict.fromkeys(drifted, 0.3), missing_scans={10})
    topics, frames = robot_names()
    settings = ExtractSettings(
        topics=topics, frames=frames, distances=label_distances(1.0, 3),
        edges=range_edges(math.radians(60), 2),
        threshold=1.0, min_valid_beam_fraction=0.5, tolerances=TOLERANCES, sync_tolerance=0.02,
        image_size=(80, 64),
        default_mount_yaw=0.0,  # the bag's /tf_static (0.3 rad) must win, or the wall shifts right
    )
    labelled = label_bag(read_bag(bag, topics, frames, image_size=(80, 64)), settings)

    labels, mask = expected_by_hand(40, drifted, missing_scan=10)
    assert labelled.mount_yaw == pytest.approx(0.3)
    assert labelled.dropped == 1 and labelled.dropped_by_reason == {"no_scan": 1, "no_odom": 0}
    np.testing.assert_array_equal(labelled.mask, mask)
    np.testing.assert_array_equal(labelled.labels, labels)
    # Spot checks, read straight off the geometry.
    row_of = {i: r for r, i in enumerate(i for i in range(40) if i != 10)}
    np.testing.assert_array_equal(labelled.mask[row_of[15], :, 0], [True, False, True])  # j = 25 drifted
    np.testing.assert_array_equal(labelled.labels[row_of[15], :, 0], [0, 0, 1])  # j = 35: wall at 0.26 m
    np.testing.assert_array_equal(labelled.mask[row_of[0], :, 0], [True, False, True])  # j = 10 missing
    np.testing.assert_array_equal(labelled.mask[row_of[35], :, 0], [True, False, False])  # past the end


def reference_labels(contents: BagContents, settings: ExtractSettings) -> tuple[np.ndarray, np.ndarray]:
    """Labels and mask of every camera frame kept, one frame, distance and beam at a time in plain Python:
    the slow definition (thesis 4.2, eq. 9, REP 117 readings) the vectorized extraction must equal."""
    scans, odom, camera = contents.scans, contents.odometry, contents.camera
    assert camera is not None
    tol, edges, ranges = settings.sync_tolerance, settings.edges, len(settings.edges) - 1
    mount_yaw = settings.default_mount_yaw if contents.laser_mount_yaw is None else contents.laser_mount_yaw

    def nearest(stamps: np.ndarray, t: float) -> int | None:
        best = min(range(len(stamps)), key=lambda j: (abs(stamps[j] - t), j))  # ties: the earlier one
        return best if abs(stamps[best] - t) <= tol else None

    progress = [0.0]  # along the mid-step heading
    for a, b in zip(odom.pose[:-1], odom.pose[1:], strict=True):
        heading = a[2] + math.remainder(b[2] - a[2], 2 * math.pi) / 2
        progress.append(progress[-1] + math.cos(heading) * (b[0] - a[0]) + math.sin(heading) * (b[1] - a[1]))

    def cell(scan: int, r: int) -> tuple[int, bool]:
        """(obstacle, known) of range r in one scan."""
        hits = valid = beams = 0
        for k, reading in enumerate(scans.ranges[scan]):
            angle = math.remainder(scans.angle_min + k * scans.angle_increment + mount_yaw, 2 * math.pi)
            inside = edges[r] >= angle > edges[r + 1] or (r == ranges - 1 and angle == edges[r + 1])
            if not inside:
                continue
            beams += 1
            measured = scans.range_min <= reading <= scans.range_max
            obstacle = reading == -math.inf or (measured and reading <= settings.threshold)
            hits += obstacle
            valid += obstacle or reading == math.inf or measured
        return int(hits > 0), hits > 0 or (valid > 0 and valid >= settings.min_valid_beam_fraction * beams)

    samples = [(float(t), s, o) for s, t in enumerate(scans.stamps)
               if (o := nearest(odom.stamps, float(t))) is not None]
    labels, mask = [], []
    for t in camera.stamps:
        scan, row = nearest(scans.stamps, float(t)), nearest(odom.stamps, float(t))
        if scan is None or row is None:
            continue
        x, y, yaw = odom.pose[row]
        later = [(s, o) for stamp, s, o in samples if stamp >= t - tol]
        frame_labels = np.zeros((len(settings.distances), ranges), np.uint8)
        frame_mask = np.zeros_like(frame_labels, dtype=bool)
        for p, d in enumerate(settings.distances):
            if not later:
                continue
            s, o = min(later, key=lambda so: abs(progress[so[1]] - progress[row] - d))  # first of ties
            sx, sy, syaw = odom.pose[o]
            dx = math.cos(yaw) * (sx - x) + math.sin(yaw) * (sy - y)
            dy = -math.sin(yaw) * (sx - x) + math.cos(yaw) * (sy - y)
            tolerances = settings.tolerances
            if (abs(dx - d) <= tolerances.forward and abs(dy) <= tolerances.lateral
                    and abs(math.remainder(syaw - yaw, 2 * math.pi)) <= tolerances.heading):
                for r in range(ranges):
                    obstacle, known = cell(s, r)
                    frame_mask[p, r] = known
                    frame_labels[p, r] = obstacle if known else 0
        labels.append(frame_labels)
        mask.append(frame_mask)
    return np.array(labels), np.array(mask)


@pytest.mark.parametrize("seed", [0, 1])
def test_labels_and_mask_equal_the_slow_reference_computation(make_bag: Callable[..., Path], seed: int
                                                               ) -> None:
    """A bag with every kind of laser reading (NaN, -inf, +inf, 0.0, beyond range_max), a drifting
    odometry, a missing scan and a repeated frame: the extraction's labels are the reference's."""
    rng = np.random.default_rng(seed)

    def readings(ranges: np.ndarray) -> np.ndarray:
        ranges = ranges.copy()
        kinds = rng.random(ranges.shape)
        blinded = rng.uniform(0.0, 0.8, (len(ranges), 1))  # NaN share per scan: some ranges too few valid
        ranges[kinds < blinded] = np.nan
        for kind, value in ((0.05, -np.inf), (0.03, 0.0), (0.03, 20.0)):
            ranges[(kinds >= blinded) & (kinds < blinded + kind)] = value
            blinded = blinded + kind
        return ranges

    bag = make_bag("reference", frames=30, beams=200, wall=Wall(1.6 + 0.3 * seed, -0.4, 0.8),
                   mount_yaw=0.1 + 0.2 * seed, drift={7: 0.1, 12: -0.3, 20: 0.05}, missing_scans={4, 15},
                   repeated_frames={9}, ranges_override=readings)
    topics, frames = robot_names()
    settings = ExtractSettings(
        topics=topics, frames=frames, distances=label_distances(1.5, 6),
        edges=range_edges(math.radians(70), 4),
        threshold=0.9, min_valid_beam_fraction=0.5, tolerances=Tolerances(0.06, 0.15, math.radians(10)),
        sync_tolerance=0.03, image_size=(80, 64), default_mount_yaw=0.0)
    contents = read_bag(bag, topics, frames, image_size=(80, 64))
    labelled = label_bag(contents, settings)
    labels, mask = reference_labels(contents, settings)
    assert labelled.mask.any() and (~labelled.mask).any() and labelled.labels.any()  # not a trivial bag
    np.testing.assert_array_equal(labelled.mask, mask)
    np.testing.assert_array_equal(labelled.labels, labels)
