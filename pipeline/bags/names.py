"""What names and identifies a bag: the robot's topic and frame names, the message types and the
typestore bags are written and read with, finding bags in a folder (never a writer's staging folder),
their content hash and metadata, and the acquisition's manifest beside them."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

import yaml
from omegaconf import DictConfig
from rosbags.typesys import Stores, get_typestore

from pipeline.runtime.errors import BagError

PARTIAL_SUFFIX = ".partial"  # a writer's staging folder: `.<name>.partial/`
MANIFEST = "manifest.json"  # the acquisition's list of the bags of its plan, beside them
ROS2_STORAGE_SUFFIXES = (".mcap", ".db3")

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
TF_TYPE = "tf2_msgs/msg/TFMessage"

# Bags without embedded definitions (rosbag2 sqlite3 before Iron) are read with Humble's types.
HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
_YamlLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # the C parser is ~20x faster


class _NamesFromConfig:
    """`from_cfg`: one string per dataclass field, read from the config mapping of that group."""

    @classmethod
    def from_cfg(cls, names: DictConfig | Mapping[str, str]) -> Self:
        return cls(**{key: str(names[key]) for key in cls.__dataclass_fields__})  # type: ignore[attr-defined]


@dataclass(frozen=True)
class TopicNames(_NamesFromConfig):
    """Topic names of one robot (`cfg.robot.topics`)."""

    image: str
    scan: str
    odom: str
    ground_truth: str
    tf_static: str


@dataclass(frozen=True)
class FrameNames(_NamesFromConfig):
    """TF frame ids of one robot (`cfg.robot.frames`)."""

    base: str
    odom: str
    world: str
    camera: str
    laser: str


def find_bags(root: Path) -> list[Path]:
    """Every bag candidate under `root`, sorted: ROS 1 `.bag` files, ROS 2 bag folders (or folders
    that look like an unfinished one: storage files but no metadata.yaml) and loose `.mcap`/`.db3`
    files. Writer staging folders (`.<name>.partial`) are never returned."""
    return [path for path, is_bag in _walk(Path(root)) if is_bag]


def find_empty_folders(root: Path) -> list[Path]:
    """Folders under `root` with no bag candidate anywhere inside (e.g. a recording that never wrote a
    file), outermost only, sorted; `find_bags` passes over them without a word."""
    return [path for path, is_bag in _walk(Path(root)) if not is_bag]


def _walk(root: Path) -> list[tuple[Path, bool]]:
    """(path, True) for each bag candidate and (folder, False) for each folder holding none, in order."""
    found: list[tuple[Path, bool]] = []

    def visit(directory: Path) -> bool:
        """Whether `directory` holds a bag candidate."""
        any_bag = False
        for entry in sorted(p for p in directory.iterdir() if not p.name.startswith(".")):
            if entry.is_dir():
                if (entry / "metadata.yaml").exists() or any(
                        p.suffix in ROS2_STORAGE_SUFFIXES for p in entry.iterdir()):
                    found.append((entry, True))
                    any_bag = True
                else:
                    start = len(found)
                    if visit(entry):
                        any_bag = True
                    else:
                        del found[start:]  # report the outermost empty folder only
                        found.append((entry, False))
            elif entry.suffix == ".bag" or entry.suffix in ROS2_STORAGE_SUFFIXES:
                found.append((entry, True))
                any_bag = True
        return any_bag

    if root.is_dir():
        visit(root)
    return found


def is_partial(path: Path) -> bool:
    """True for a writer's staging folder or anything inside one."""
    return any(part.startswith(".") and part.endswith(PARTIAL_SUFFIX) for part in Path(path).parts)


def storage_files(path: Path) -> list[Path]:
    """The files that hold a bag's messages, in name order: the file itself for a ROS 1 bag or a loose
    `.mcap`/`.db3`; for a ROS 2 folder every file in it but `metadata.yaml` (and hidden files)."""
    path = Path(path)
    if not path.is_dir():
        return [path]
    return sorted(p for p in path.iterdir()
                  if p.is_file() and p.name != "metadata.yaml" and not p.name.startswith("."))


def content_hash(path: Path) -> str:
    """sha256 of a bag's recorded messages: its storage files' bytes, in name order. Names and
    metadata.yaml are left out, so a recording is the same bag in any packaging: a ROS 2 folder, a
    loose copy of its `.mcap`, renamed or copied. Raises BagError for a folder without storage file."""
    files = storage_files(path)
    if not files:
        raise BagError(path, "empty bag: no storage file (.mcap or .db3) in the folder")
    digest = hashlib.sha256()
    for file in files:
        with file.open("rb") as stream:
            while block := stream.read(1 << 20):
                digest.update(block)
    return digest.hexdigest()


def read_metadata(path: Path) -> dict[str, str]:
    """The bag's custom metadata (world family, seed, ...) written by `write_bag`; empty when the
    bag has none (ROS 1, bags from other recorders)."""
    info = bag_information(path) or {}
    return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}


def bag_information(path: Path) -> dict[str, Any] | None:
    """`rosbag2_bagfile_information` of a ROS 2 bag folder; None for anything else."""
    meta_file = Path(path) / "metadata.yaml"
    if not meta_file.is_file():
        return None
    try:
        information = yaml.load(meta_file.read_text(encoding="utf-8"), Loader=_YamlLoader)
        return dict(information["rosbag2_bagfile_information"])
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise BagError(path, f"metadata.yaml is not rosbag2 metadata ({exc})") from exc
