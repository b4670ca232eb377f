"""What both kinds of acquire job share: writing a finished recording as a bag with its manifest entry,
the sensor cost measurement that sets the stage's frame-rate yardstick, and the check of the counts that
size their plans (one `ConfigError` naming the key, before anything is simulated or written)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Protocol

from omegaconf import DictConfig, OmegaConf

from pipeline.bags.names import FrameNames, TopicNames
from pipeline.bags.writer import write_bag
from pipeline.runtime.atomic import naming_file
from pipeline.runtime.errors import ConfigError
from sim.types import Recording


class BagJob(Protocol):
    """An acquire job: where its bags come from and what they are called (read-only, so the frozen job
    dataclasses satisfy it)."""

    @property
    def family(self) -> str: ...
    @property
    def world_index(self) -> int: ...
    @property
    def world_seed(self) -> int: ...
    @property
    def params_hash(self) -> str: ...
    @property
    def robot(self) -> dict[str, Any]: ...
    @property
    def topics(self) -> dict[str, str]: ...
    @property
    def frames(self) -> dict[str, str]: ...

    def bag_name(self, recording: int) -> str: ...


SENSOR_CALIBRATION_CALLS = 10


def count(cfg: DictConfig, key: str, minimum: int = 0) -> int:
    """The integer parameter `key`, at least `minimum`; a ConfigError naming it otherwise."""
    value = OmegaConf.select(cfg, key, default=None)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{key} = {value!r}: expected an integer >= {minimum}")
    return value


def sensor_costs(sim: Any, calls: int = SENSOR_CALIBRATION_CALLS) -> tuple[float, float]:
    """Seconds of one camera render and one laser scan in this world: the means of those the job made
    (`Simulator.sensor_times`, timed as they were made, at the poses recorded from), else of `calls`
    of each made now at the robot's pose. The extra calls cost about 5% of a world of 2 bags and timed
    one view only, the last goal's (an obstacle 0.45 m ahead), not the views the frames show."""
    measured = sim.sensor_times.means()
    if measured is not None:
        return measured
    start = time.perf_counter()
    for _ in range(calls):
        sim.camera()
    middle = time.perf_counter()
    for _ in range(calls):
        sim.scan()
    return (middle - start) / calls, (time.perf_counter() - middle) / calls


def save_recording(job: BagJob, index: int, recording: Recording, length_m: float, out_dir: Path,
                   progress: Any = None, **extra: Any) -> dict[str, Any]:
    """Write the job's `index`-th bag unless it exists; its manifest entry (with `extra` fields)."""
    name = job.bag_name(index)
    entry = {
        "name": name, "family": job.family, "world_index": job.world_index, "world_seed": job.world_seed,
        "recording": index, "kind": recording.kind, "frames": len(recording.camera),
        "length_m": round(length_m, 4),
        "duration_s": round(recording.camera[-1].stamp - recording.camera[0].stamp, 4)
        if recording.camera else 0.0,
        "collisions": recording.collisions,
        "state_timeouts": {str(k): v for k, v in sorted(recording.timeouts.items())},
        "params_hash": job.params_hash,
        **extra,
    }
    if not (out_dir / name).exists():
        with naming_file(out_dir / name):
            write_bag(
                out_dir / name, camera=recording.camera, scans=recording.scans, odometry=recording.odometry,
                ground_truth=recording.ground_truth, topics=TopicNames.from_cfg(job.topics),
                frames=FrameNames.from_cfg(job.frames),
                laser_mount_yaw=float(job.robot["laser"]["mount_yaw"]),
                metadata={k: str(entry[k]) for k in
                          ("family", "world_seed", "world_index", "recording", "kind", "params_hash")},
            )
    if progress is not None:
        progress.put(len(recording.camera))
    return entry
