"""Labels (thesis 4.2.1-4.2.3): the numpy building blocks, and a synthetic bag whose labels and mask
were worked out by hand."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pipeline.bags.reader import read_bag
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
