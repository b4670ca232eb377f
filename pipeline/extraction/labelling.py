"""Labelling one bag: each anchor (camera frame, or scan) gets the obstacle labels of the scans taken
where odometry places the robot d_k ahead (thesis 4.2)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.bags.reader import BagContents, read_bag
from pipeline.extraction.settings import ExtractSettings
from pipeline.labelling.labels import (
    forward_progress,
    gather_labels,
    match_distances,
    obstacle_table,
    within_recording,
)
from pipeline.labelling.sync import time_table
from pipeline.runtime.errors import BagError


@dataclass
class LabelledRun:
    """Labelled anchors (camera frames, or scans when labelling without images) of one bag."""

    stamps: np.ndarray
    pose: np.ndarray
    labels: np.ndarray
    mask: np.ndarray  # (N, P, R): placed, and the sample's range known (enough valid beams)
    placed: np.ndarray  # (N, P): odometry placed a sample d_k ahead (see labels.match_distances)
    within_recording: np.ndarray  # (N, P): the run goes on for d_k (see labels.within_recording)
    images: np.ndarray | None
    dropped: int  # anchors without a scan or odometry within the sync tolerance
    dropped_by_reason: dict[str, int]
    mount_yaw: float
    beams: int  # laser beams within the span, over all the bag's scans
    invalid_beams: dict[str, int]  # of those, the invalid ones by kind (labels.INVALID_KINDS)


def label_scan_odometry(contents: BagContents, settings: ExtractSettings) -> LabelledRun:
    """Labels with each scan as the anchor: the laser/odometry half of extraction, for bags with no
    camera (e.g. the real TurtleBot 4 bag)."""
    return _label(contents, settings, "scan", contents.scans.stamps)


def label_bag(contents: BagContents, settings: ExtractSettings) -> LabelledRun:
    """Labels for every camera frame that has a scan and odometry within the sync tolerance."""
    if contents.camera is None:
        raise ValueError("bag was read without images; use label_scan_odometry")
    return _label(contents, settings, "camera", contents.camera.stamps)


def read_and_label(path: Path, settings: ExtractSettings) -> tuple[BagContents, LabelledRun]:
    """Read the bag at `path` with its images and label it; a bag with no labelled frame is a BagError."""
    contents = read_bag(path, settings.topics, settings.frames, image_size=settings.image_size)
    labelled = label_bag(contents, settings)
    if len(labelled.labels) == 0:
        raise BagError(path, f"no camera frame has a scan and odometry within {settings.sync_tolerance} s")
    return contents, labelled


def _label(contents: BagContents, settings: ExtractSettings, anchor: str, anchor_stamps: np.ndarray
           ) -> LabelledRun:
    scans, odometry = contents.scans, contents.odometry
    tol = settings.sync_tolerance
    mount_yaw = settings.default_mount_yaw if contents.laser_mount_yaw is None else contents.laser_mount_yaw
    table = obstacle_table(scans.ranges, scans.beam_angles(mount_yaw), settings.edges, settings.threshold,
                           scans.range_min, scans.range_max, settings.min_valid_beam_fraction)
    samples, _ = time_table("scan", {"scan": scans.stamps, "odom": odometry.stamps}, tol)
    streams = {anchor: anchor_stamps, "scan": scans.stamps, "odom": odometry.stamps}
    anchors, dropped = time_table(anchor, streams, tol)

    progress = forward_progress(odometry.pose)
    anchor_odom, sample_odom = anchors["odom"], samples["odom"]
    anchor_time = anchors.stamps
    # Samples from the anchor's own moment on (its synchronised scan may be slightly earlier).
    first = np.searchsorted(samples.stamps, anchor_time - tol, side="left")
    index, valid = match_distances(odometry.pose[anchor_odom], progress[anchor_odom], first,
                                   odometry.pose[sample_odom], progress[sample_odom], settings.distances,
                                   settings.tolerances)
    sample_scan = samples["scan"]
    labels, mask = gather_labels(table.obstacle[sample_scan], table.known[sample_scan], index, valid)
    reachable = within_recording(progress[anchor_odom], first, progress[sample_odom], settings.distances,
                                 settings.tolerances.forward)
    images = None
    if anchor == "camera" and contents.camera is not None:
        images = contents.camera.images[anchors["camera"]]
    return LabelledRun(stamps=anchor_time, pose=odometry.pose[anchor_odom], labels=labels, mask=mask,
                       placed=valid, within_recording=reachable, images=images,
                       dropped=len(anchor_stamps) - len(anchors), dropped_by_reason=dropped,
                       mount_yaw=mount_yaw, beams=table.beams, invalid_beams=table.invalid)
