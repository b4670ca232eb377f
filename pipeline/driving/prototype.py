"""The simulation prototype tests of thesis 4.4.3, automated and scored: the model on raw camera frames
of placed scenes (empty areas, correct distances, correct ranges) and on the unknown family's frames; and
ours, empty floors in every family's look, where a false obstacle on the map can wall a robot in."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from sklearn.metrics import roc_auc_score

from pipeline.evaluation.intervals import wilson_interval
from pipeline.labelling.oracle import GridGeometry
from sim.control.zones import zone_columns, zone_means
from sim.obstacles import ObstacleSpec
from sim.params import RobotParams, WorldSpec
from sim.simulator import Simulator
from sim.types import Pose2D

Predict = Callable[[np.ndarray], np.ndarray]
ZONES = ("left", "mid", "right")
POST_RADIUS = 0.25  # m: a post small enough to stay inside one zone at the tested distances
POST_RGBA = (0.2, 0.3, 0.7, 1.0)  # the known families' plain cylinder colour


@dataclass(frozen=True)
class Scene:
    """What the prototype sees: the robot at the arena centre facing +x, optionally one post."""

    start: Pose2D
    post: tuple[float, float] | None


def observe(scene: Scene, base: WorldSpec, robot: RobotParams, seed: int, predict: Predict,
            grid: GridGeometry) -> tuple[np.ndarray, np.ndarray]:
    """(prediction, laser grid) of one scene in an obstacle-free arena of the training family's look."""
    post = () if scene.post is None else (
        ObstacleSpec("cylinder", scene.post[0], scene.post[1], (POST_RADIUS,), 1.0, 0.0, POST_RGBA),)
    world = replace(base, seed=seed, obstacle_count=(0, 0))
    with Simulator(world, robot, seed, start=scene.start, extra_obstacles=post) as sim:
        prediction = predict(sim.camera().rgb)
        truth = grid.laser(sim.scan())
    return prediction, truth


def empty_scenes(count: int, rng: np.random.Generator) -> list[Scene]:
    """Views near the centre in every direction: the walls stay beyond D + threshold."""
    return [Scene(Pose2D(float(rng.uniform(-1.5, 1.5)), float(rng.uniform(-1.5, 1.5)),
                         2 * math.pi * k / count - math.pi), None) for k in range(count)]


def distance_scenes(distances: list[float]) -> list[Scene]:
    """A post straight ahead whose surface is `d` metres from the robot centre."""
    return [Scene(Pose2D(0.0, 0.0, 0.0), (d + POST_RADIUS, 0.0)) for d in distances]


def range_scenes(distances: list[float], bearing_deg: float) -> list[Scene]:
    """A post at each distance to the left, centre and right (bearing +b, 0, -b); the bearing must
    keep the post within `threshold` of some pose ahead inside the span, or no label could see it."""
    return [Scene(Pose2D(0.0, 0.0, 0.0), (d * math.cos(b), d * math.sin(b)))
            for d in distances for b in (math.radians(bearing_deg), 0.0, -math.radians(bearing_deg))]


def rise_row(grid: np.ndarray, threshold: float) -> int:
    """The nearest row whose mid zone exceeds `threshold` (P if none): where the obstacle begins."""
    mid = grid[:, zone_columns(grid.shape[1])[1]].mean(axis=1)
    above = np.flatnonzero(mid > threshold)
    return int(above[0]) if len(above) else grid.shape[0]


def score_empty(predictions: np.ndarray, limit: float) -> dict[str, Any]:
    """No obstacle in view: pass when 95 % of the frames stay below `limit` in every cell."""
    frame_max = predictions.reshape(len(predictions), -1).max(axis=1)
    p95 = float(np.percentile(frame_max, 95))
    return {"frames": len(predictions), "max": float(frame_max.max()), "mean": float(predictions.mean()),
            "p95_frame_max": p95, "limit": limit, "passed": p95 < limit}


def score_floors(predictions: Mapping[str, np.ndarray], rows: slice, threshold: float, limit: float
                 ) -> dict[str, Any]:
    """Per family, the share of views of an empty floor (N, P, R) that put a false obstacle on the map (a
    cell of `rows` above `threshold`), with its Wilson interval; pass when no family's exceeds `limit`."""
    cases: list[dict[str, Any]] = []
    for family, frames in predictions.items():
        alarms = int((frames[:, rows] > threshold).any(axis=(1, 2)).sum())
        low, high = wilson_interval(alarms, len(frames))
        cases.append({"family": family, "views": len(frames), "false_obstacle_share": alarms / len(frames),
                      "ci95_low": low, "ci95_high": high})
    return {"rows": [rows.start, rows.stop], "threshold": threshold, "limit": limit, "cases": cases,
            "passed": all(case["false_obstacle_share"] <= limit for case in cases)}


def score_distances(predictions: np.ndarray, truths: np.ndarray, distances: list[float],
                    threshold: float, pass_fraction: float) -> dict[str, Any]:
    """The predicted rise row within two rows of the laser grid's, for enough of the distances."""
    cases = []
    for d, prediction, truth in zip(distances, predictions, truths, strict=True):
        predicted, expected = rise_row(prediction, threshold), rise_row(truth, 0.5)
        cases.append({"distance_m": d, "predicted_row": predicted, "true_row": expected,
                      "within_two_rows": abs(predicted - expected) <= 2})
    fraction = float(np.mean([c["within_two_rows"] for c in cases]))
    return {"cases": cases, "within_two_rows_fraction": fraction, "pass_fraction": pass_fraction,
            "passed": fraction >= pass_fraction}


def score_ranges(predictions: np.ndarray, truths: np.ndarray, scenes: list[Scene]) -> dict[str, Any]:
    """Left / centre / right posts: the zone with the highest mean must be the post's zone (the laser
    grid's zone means are listed beside, to show the scene is one the labels can tell apart)."""
    cases = []
    for prediction, truth, scene in zip(predictions, truths, scenes, strict=True):
        assert scene.post is not None, "every range scene has a post"
        x, y = scene.post
        expected = ZONES[1] if abs(y) < 1e-9 else ZONES[0] if y > 0 else ZONES[2]
        means = zone_means(prediction)
        cases.append({"distance_m": round(math.hypot(x, y), 3), "expected": expected,
                      "predicted": ZONES[int(np.argmax(means))],
                      "zone_means": [round(float(m), 3) for m in means],
                      "laser_zone_means": [round(float(m), 3) for m in zone_means(truth)]})
    correct = [c["expected"] == c["predicted"] for c in cases]
    return {"cases": cases, "correct_fraction": float(np.mean(correct)), "passed": all(correct)}


def score_unknown(pairs: Mapping[str, tuple[np.ndarray, np.ndarray]], family: str,
                  pass_auc: float) -> dict[str, Any]:
    """Pooled-cell AUC and accuracy of the camera predictions against the laser grid, per family;
    the test is on `family` (the unknown one), the others are there to compare with."""
    per_family = {}
    for name, (predictions, truths) in pairs.items():
        scores, labels = predictions.ravel(), truths.ravel() > 0.5
        both = 0 < labels.sum() < len(labels)
        per_family[name] = {
            "frames": len(predictions),
            "auc": float(roc_auc_score(labels, scores)) if both else float("nan"),
            "accuracy": float(((scores > 0.5) == labels).mean()) if len(labels) else float("nan"),
            "positive_share": float(labels.mean()) if len(labels) else float("nan"),
        }
    auc = per_family.get(family, {}).get("auc", float("nan"))
    return {"family": family, "per_family": per_family, "pass_auc": pass_auc,
            "passed": bool(np.isfinite(auc) and auc >= pass_auc)}
