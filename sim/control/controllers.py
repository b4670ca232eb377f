"""The controller registry: each name of the `controller` config group (and `blind`) to the factory
that builds it from its parameters, so that the names come from one place."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from sim.control.bug import VisBug
from sim.control.intermediary import VersionOne, VersionTwo
from sim.control.mapped import VersionThree
from sim.control.motion import Blind, Controller, Motion
from sim.control.occupancy import CAMERA_BERTH, CAMERA_MARGIN, MapParams, OccupancyMap
from sim.grid import LabelGrid

BLIND = "blind"  # the lower bound: no sensor, so no config of its own


def make_memory(params: Mapping[str, Any] | None, layout: LabelGrid) -> OccupancyMap | None:
    """The `memory` block of a controller config as an occupancy map; None when absent or disabled."""
    if not params or not params.get("enabled", True):
        return None
    return OccupancyMap(layout, MapParams.from_dict(params))


def for_camera(params: Mapping[str, Any]) -> dict[str, Any]:
    """A controller config for camera grids: its map's `clearance` widened by the memory block's
    `camera_margin`, and its `berth` by `camera_berth`. The clearance is the robot's radius plus the
    error in where the grids place an obstacle: a few cm for the laser's, while the camera's tips are a
    distance step (0.2 m) apart and its grids miss some views of what they saw before, so it keeps a
    wider berth, and a wider one still where the detour allows."""
    memory = params.get("memory")
    if not memory or not (memory.get(CAMERA_MARGIN) or memory.get(CAMERA_BERTH)):
        return dict(params)
    clearance = float(memory["clearance"]) + float(memory.get(CAMERA_MARGIN, 0.0))
    berth = float(memory["berth"]) + float(memory.get(CAMERA_BERTH, 0.0))
    return {**params, "memory": {**memory, "clearance": clearance, "berth": berth}}


def _version_one(motion: Motion, params: Mapping[str, Any], half_fov: float, layout: LabelGrid) -> Controller:
    return VersionOne(motion, float(params["threshold"]), float(params["max_detour_deg"]),
                      float(params["side_threshold"]),
                      float(params["distance"]), float(params["small_deg"]), float(params["large_deg"]),
                      float(params["around_deg"]),
                      make_memory(params.get("memory"), layout))


def _version_two(motion: Motion, params: Mapping[str, Any], half_fov: float, layout: LabelGrid) -> Controller:
    return VersionTwo(motion, float(params["threshold"]), float(params["max_detour_deg"]),
                      int(params["rows"]), float(params["slow_speed"]), tuple(params["near"]),
                      tuple(params["far"]), float(params["wall_deg"]),
                      make_memory(params.get("memory"), layout))


def _version_three(motion: Motion, params: Mapping[str, Any], half_fov: float, layout: LabelGrid
                   ) -> Controller:
    memory = make_memory(params["memory"], layout)
    if memory is None:
        raise ValueError("controller v3 steers on its map: controller.memory.enabled must be true")
    return VersionThree(motion, memory, float(params["slow_speed"]), float(params["turn_step_deg"]),
                        int(params["recovery_steps"]), float(params["progress"]),
                        float(params["berth_detour_deg"]))


def _visbug(motion: Motion, params: Mapping[str, Any], half_fov: float, layout: LabelGrid) -> Controller:
    return VisBug(motion, float(params["threshold"]), int(params["rows"]), float(params["hug_rate"]),
                  float(params["m_line_tolerance"]), half_fov)


def _blind(motion: Motion, params: Mapping[str, Any], half_fov: float, layout: LabelGrid) -> Controller:
    return Blind(motion)


Factory = Callable[[Motion, Mapping[str, Any], float, LabelGrid], Controller]
CONTROLLERS: dict[str, Factory] = {
    "v1": _version_one, "v2": _version_two, "v3": _version_three, "visbug": _visbug, BLIND: _blind,
}
AVOIDANCE = tuple(name for name in CONTROLLERS if name != BLIND)  # the names `controller.name` may take


def make_controller(params: Mapping[str, Any], max_linear: float, max_angular: float,
                    half_fov: float, layout: LabelGrid) -> Controller:
    """The controller named by `params["name"]` (the `controller` config group), or `blind`;
    `layout` places the grid's cells for the obstacle memory."""
    name = params["name"]
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; expected one of {', '.join(CONTROLLERS)}")
    motion = Motion(
        speed=float(params["speed"]), gain=float(params["gain"]),
        heading_gate=math.radians(float(params["heading_gate_deg"])),
        max_linear=max_linear, max_angular=max_angular, goal_tolerance=float(params["goal_tolerance"]),
    )
    return CONTROLLERS[name](motion, params, half_fov, layout)
