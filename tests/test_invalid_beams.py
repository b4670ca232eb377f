"""Laser readings as REP 117 defines them, in the labels: -inf is an obstacle closer than range_min,
+inf no return (free), NaN and readings outside [range_min, range_max] invalid. A range whose beams
are mostly invalid is unknown (masked), never free; extract counts the invalid beams per bag and the
report warns about a bag with many.

The bag tests run the extract stage on synthetic bags (testing/bags.py) with a 2 x 2 grid whose
labels follow from the geometry: frames every 5 cm (0.5 m/s, 10 Hz), distances 0, 0.5 and 1 m, so
the sample of anchor i at distance k is frame j = i + 10 k, placed when j < frames (past the end the
nearest frame is >= 5 cm off, beyond the 3 cm forward tolerance).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pipeline.dataset.schema import Dataset, read_dataset
from pipeline.extract import run
from pipeline.extraction.settings import ExtractSettings
from pipeline.labelling.labels import classify_beams, obstacle_table
from pipeline.reporting.inputs import RunOutputs
from pipeline.reporting.monitoring import invalid_beams, monitor_run
from pipeline.runtime import config
from pipeline.runtime.errors import ConfigError
from sim.grid import range_edges
from testing.bags import SyntheticRun, Wall, scan_ranges, write_synthetic_bag

pytestmark = pytest.mark.faults  # the fault and bad-input suite (docs/reliability.md)

GRID = ("grid.positions=3", "grid.distance=1.0", "grid.ranges=2", "grid.span_deg=60",
        "grid.threshold=1.0", "extract.tolerance.forward=0.03", "extract.sync_tolerance_s=0.02",
        "extract.min_valid_beam_fraction=0.5", "extract.preview_frames=2")
STEP = 0.05  # m between frames
BEAM_DEG = -110.0 + 220.0 / 665 * np.arange(666)  # the factory's 666 beams over 220 deg, mount yaw 0
LEFT = (BEAM_DEG > 0) & (BEAM_DEG <= 30)  # range 0 of the 60 deg span (positive angles are left)
IN_SPAN = np.abs(BEAM_DEG) <= 30


def extract(tmp_path: Path, stage_paths: list[str], runs: dict[str, SyntheticRun]
            ) -> tuple[Dataset, dict[str, Any]]:
    """Run the extract stage on one bag per entry, its outputs under `tmp_path` (`stage_paths`); the dataset
    and metrics.json it wrote."""
    bags = tmp_path / "bags"
    for i, (name, geometry) in enumerate(runs.items()):
        write_synthetic_bag(bags, name, replace(geometry, start=10.0 * i),
                            metadata={"family": "dense", "seed": str(i)})
    run(config.compose([*stage_paths, f"extract.input_dir={bags}", *GRID]))
    metrics = json.loads((tmp_path / "reports/extract/metrics.json").read_text())
    return read_dataset(tmp_path / "data/dataset.h5"), metrics


def rows_of(dataset: Dataset, bag: str) -> np.ndarray:
    return np.flatnonzero(dataset.bag_index == dataset.meta.bag_names.index(bag))


def sample_frames(frames: int) -> tuple[np.ndarray, np.ndarray]:
    """j (frames, 3): the sample of anchor i at distance k; placed (frames, 3): j lies in the run."""
    j = np.arange(frames)[:, None] + 10 * np.arange(3)[None, :]
    return j, j < frames


# --- the beam rules ---

def test_each_reading_is_an_obstacle_free_or_invalid_as_rep_117_says() -> None:
    readings = np.array([-np.inf, 0.05, 0.5, 1.0, 1.01, 10.0, np.inf, np.nan, 0.0, 0.01, 10.5], np.float32)
    obstacle, free = classify_beams(readings, threshold=1.0, range_min=0.05, range_max=10.0)
    # -inf and [range_min, threshold]: obstacle; beyond the threshold up to range_max, and +inf: free;
    # NaN, the drivers' 0.0, below range_min and above range_max: neither.
    np.testing.assert_array_equal(obstacle, [1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(free, [0, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0])


def test_a_range_is_free_only_with_enough_valid_beams_and_any_obstacle_beam_makes_it_one() -> None:
    angles = np.radians([25.0, 20.0, 10.0, 5.0, -5.0, -10.0, -20.0, -25.0, 80.0])  # 4 per range, 1 outside
    edges = range_edges(math.radians(60), 2)
    nan, inf = np.nan, np.inf
    ranges = np.array([
        [nan, nan, nan, 2.0, nan, nan, 2.0, inf, nan],          # left 1 of 4 valid; right 2 of 4
        [nan, nan, nan, -inf, 0.0, 0.0, 0.0, 0.0, nan],          # left -inf among NaN; right only 0.0
        [0.0, 12.0, nan, 0.5, 3.0, 3.0, 3.0, 3.0, 0.0],          # left a hit among invalid beams
    ], dtype=np.float32)

    def table(fraction: float) -> Any:
        return obstacle_table(ranges, angles, edges, threshold=1.0, range_min=0.05, range_max=10.0,
                              min_valid_fraction=fraction)

    half = table(0.5)
    np.testing.assert_array_equal(half.obstacle, [[0, 0], [1, 0], [1, 0]])
    np.testing.assert_array_equal(half.known, [[False, True], [True, False], [True, True]])
    # Fraction 0 still needs one valid beam: a range of 0.0 readings is never free.
    np.testing.assert_array_equal(table(0.0).known, [[True, True], [True, False], [True, True]])
    np.testing.assert_array_equal(table(1.0).known, [[False, False], [True, False], [True, True]])
    # Counted within the span only: the beam at 80 degrees reads NaN or 0.0 and is not counted.
    assert half.beams == 3 * 8
    assert half.invalid == {"nan": 5 + 3 + 1, "below_min": 4 + 1, "above_max": 1}


def test_a_range_without_beams_is_unknown() -> None:
    angles = np.radians([20.0, 10.0])  # both left: the right range has no beam at all
    ranges = np.full((2, 2), np.inf, dtype=np.float32)
    table = obstacle_table(ranges, angles, range_edges(math.radians(60), 2), 1.0, 0.05, 10.0, 0.0)
    np.testing.assert_array_equal(table.known, [[True, False], [True, False]])


def test_min_valid_beam_fraction_outside_zero_one_is_a_config_error() -> None:
    cfg = config.compose([])
    cfg.extract.min_valid_beam_fraction = 1.5  # past any check at composition: the stage's own
    with pytest.raises(ConfigError, match=r"extract.min_valid_beam_fraction must lie in \[0, 1\], got 1.5"):
        ExtractSettings.from_cfg(cfg)


# --- through the extract stage ---

def test_a_dead_laser_gives_no_known_label_and_is_counted(tmp_path: Path, stage_paths: list[str],
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    dead = SyntheticRun(frames=30, ranges_override=lambda r: np.full_like(r, np.nan))
    dataset, metrics = extract(tmp_path, stage_paths, {"dead": dead, "good": SyntheticRun(frames=30)})
    [warning] = [line for line in capsys.readouterr().err.splitlines() if "invalid" in line]
    assert "dead" in warning and "100% of the laser beams" in warning  # said once, for the dead bag only

    assert not dataset.mask[rows_of(dataset, "dead")].any()
    _, placed = sample_frames(30)
    np.testing.assert_array_equal(dataset.mask[rows_of(dataset, "good")],
                                  np.repeat(placed[:, :, None], 2, axis=2))
    assert metrics["bags"]["invalid_beam_fraction"] == {"dead": 1.0}  # the good bag has none
    counts = metrics["labels"]["invalid_beams"]
    assert counts["nan"] == counts["total"] == 30 * IN_SPAN.sum()
    assert counts["beams"] == 2 * 30 * IN_SPAN.sum() and counts["fraction"] == 0.5
    assert counts["labels_masked"] == placed.sum() * 2
    # The odometry placed every sample of both straight runs: a dead laser is no odometry failure.
    assert metrics["labels"]["unplaced_fraction_per_distance"] == [0.0, 0.0, 0.0]


def closer_than_range_min_is_minus_inf(geometry: SyntheticRun) -> Callable[[np.ndarray], np.ndarray]:
    """What a REP 117 driver records: the true distances, -inf where closer than range_min.

    (The factory itself gives +inf there, as a laser that sees nothing would.)"""
    robot_x = STEP * np.arange(geometry.frames)
    true = scan_ranges(replace(geometry, range_min=0.0), robot_x)
    return lambda _: np.where(true < geometry.range_min, -np.inf, true)


def test_readings_closer_than_range_min_are_obstacles(tmp_path: Path,
                                                       stage_paths: list[str]) -> None:
    # A 2 cm post at x = 2.01 m just left of the line (y 0..2 cm); range_min 0.5 m, threshold 1 m.
    # The beam at +0.165 deg hits it at (2.01 - x_j) m (cos = 0.999996) for every frame, the beams
    # right of the line never do: the left range reads <= 1 m from x_j >= 1.05 m (j >= 21, the post
    # 0.96 m ahead; at j = 20 it is 1.01 m), and the post is closer than range_min, so -inf, from
    # x_j > 1.51 m (j >= 31).
    geometry = SyntheticRun(frames=40, wall=Wall(2.01, 0.0, 0.02), range_min=0.5)
    geometry = replace(geometry, ranges_override=closer_than_range_min_is_minus_inf(geometry))
    recorded = geometry.ranges_override(np.zeros(0))
    assert np.isneginf(recorded[31:, LEFT]).any(axis=1).all() and not np.isneginf(recorded[:31]).any()
    dataset, metrics = extract(tmp_path, stage_paths, {"post": geometry})

    j, placed = sample_frames(40)
    expected = np.zeros((40, 3, 2), dtype=np.uint8)
    expected[:, :, 0] = placed & (j >= 21)
    np.testing.assert_array_equal(dataset.mask, np.repeat(placed[:, :, None], 2, axis=2))
    np.testing.assert_array_equal(dataset.labels, expected)
    assert dataset.labels[:9, 0, 0].sum() == 0 and dataset.labels[31:, 0, 0].all()  # the -inf frames
    assert metrics["labels"]["invalid_beams"]["total"] == 0  # -inf is a valid reading
    assert metrics["bags"]["invalid_beam_fraction"] == {}


def test_a_range_mostly_invalid_is_masked_there_only(tmp_path: Path, stage_paths: list[str]) -> None:
    # No wall: every valid beam reads +inf, every known label is free. In frames 5-9, 60% of the left
    # range's beams are NaN (too few valid); in frames 15-19, 40% (enough). A beam outside the span
    # reads NaN in every frame and counts nowhere; frames 20-21 have one 0.0 and one 12 m reading.
    left = np.flatnonzero(LEFT)
    most, some = left[:math.ceil(0.6 * len(left))], left[:math.floor(0.4 * len(left))]
    right = np.flatnonzero(IN_SPAN & ~LEFT)

    def blind(ranges: np.ndarray) -> np.ndarray:
        ranges[5:10, most] = np.nan
        ranges[15:20, some] = np.nan
        ranges[:, 0] = np.nan  # -110 deg
        ranges[20:22, right[0]] = 0.0
        ranges[20:22, right[1]] = 12.0
        return ranges

    dataset, metrics = extract(tmp_path, stage_paths, {"blind": SyntheticRun(frames=30, wall=None,
                                                                             ranges_override=blind)})
    j, placed = sample_frames(30)
    expected = np.repeat(placed[:, :, None], 2, axis=2)
    expected[:, :, 0] &= ~((j >= 5) & (j <= 9))
    np.testing.assert_array_equal(dataset.mask, expected)
    assert not dataset.labels.any()

    counts = metrics["labels"]["invalid_beams"]
    assert (counts["nan"], counts["below_min"], counts["above_max"]) == (5 * len(most) + 5 * len(some), 2, 2)
    assert counts["labels_masked"] == (placed & (j >= 5) & (j <= 9)).sum()
    fraction = metrics["bags"]["invalid_beam_fraction"]["blind"]
    assert fraction == pytest.approx(counts["total"] / (30 * IN_SPAN.sum()), abs=1e-6)


# --- the report's warning ---

def test_the_warning_names_the_worst_bag_above_the_threshold_only() -> None:
    assert invalid_beams({"a": 0.05, "b": 0.01}, max_fraction=0.05) == []
    [finding] = invalid_beams({"a": 0.06, "b": 0.3, "c": 0.0}, max_fraction=0.05)
    assert "bag b has 30.0% invalid laser beams" in finding.observed and "1 other bag too" in finding.observed
    assert "laser driver" in finding.advice and "range_min" in finding.advice


def test_a_dead_laser_run_warns_in_the_report(tmp_path: Path, stage_paths: list[str],
                                              report_outputs: Callable[..., Path]) -> None:
    checks = config.compose([]).report.checks
    healthy = monitor_run(RunOutputs(report_outputs("healthy")), checks)
    assert "invalid laser beams" in healthy.ran and not healthy.findings
    # The extract stage's own metrics of a run with a dead laser reach the check.
    dead = SyntheticRun(frames=20, ranges_override=lambda r: np.full_like(r, np.nan))
    extract(tmp_path, stage_paths, {"dead": dead, "good": SyntheticRun(frames=20)})
    fractions = RunOutputs(tmp_path / "reports").value("extract", "bags.invalid_beam_fraction")
    [finding] = invalid_beams(fractions, max_fraction=checks.invalid_beam_fraction)
    assert finding.check == "invalid laser beams" and "bag dead has 100.0%" in finding.observed
