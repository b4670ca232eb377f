"""Loads the run's parameters: `params.yaml` by default, or `conf/` composed with Hydra overrides.

Either way the whole configuration is validated when it is loaded (types from conf/, ranges declared
in `pipeline.runtime.config_schema`), so a wrong value fails in one line before any stage starts.

`python -m pipeline.params [overrides]` rewrites `params.yaml` from `conf/` exactly as `dvc exp run`
does, and refuses to write an invalid one. `python -m pipeline.params check` is the `params` stage
of dvc.yaml: it validates `params.yaml` before any other stage (and before DVC removes their
outputs) and writes a marker whose content does not change with the values.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any, TypeVar

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException
from yaml import YAMLError

from pipeline.runtime.config_schema import Schema, build_schema, problems
from pipeline.runtime.errors import ConfigError
from sim.typed import build_dataclass

T = TypeVar("T")

PROJECT_ROOT = Path(__file__).resolve().parents[2]
CONF_DIR = PROJECT_ROOT / "conf"
PARAMS_FILE = PROJECT_ROOT / "params.yaml"


def compose(overrides: Sequence[str] = (), conf_dir: Path = CONF_DIR) -> DictConfig:
    """Compose `conf/config.yaml` with Hydra overrides, resolved, as DVC writes params.yaml."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException

    try:
        with initialize_config_dir(str(conf_dir.resolve()), version_base=None):
            cfg = hydra_compose(config_name="config", overrides=list(overrides))
    except HydraException as exc:
        raise ConfigError(f"cannot compose {conf_dir} with {list(overrides)}: {exc}") from exc
    OmegaConf.resolve(cfg)
    return cfg


@lru_cache(maxsize=4)
def schema(conf_dir: Path = CONF_DIR) -> Schema:
    """The expected kinds of every key, from conf/ itself; composed once per process."""
    return build_schema(container(compose((), conf_dir), resolve=False), conf_dir)


def validate(cfg: DictConfig, source: str, conf_dir: Path = CONF_DIR) -> DictConfig:
    """`cfg`, or a ConfigError naming `source` and every key whose value has the wrong type or range."""
    try:
        values = container(cfg)
    except OmegaConfBaseException as exc:
        raise ConfigError(f"{source}: {' '.join(str(exc).split())}") from None
    found = problems(values, schema(conf_dir))
    if found:
        raise ConfigError(f"{source}: " + "; ".join(found))
    return cfg


def shown(path: Path) -> str:
    """A file as the user knows it: relative to the project when inside it."""
    full = path.resolve()
    return str(full.relative_to(PROJECT_ROOT)) if full.is_relative_to(PROJECT_ROOT) else str(path)


def composed(overrides: Sequence[str] = ()) -> DictConfig:
    """`conf/` composed with `overrides`, validated."""
    source = "conf/ with the overrides" if overrides else "conf/"
    return validate(compose(overrides), source)


def load(overrides: Sequence[str] = (), params_file: Path = PARAMS_FILE) -> DictConfig:
    """The parameters a stage runs with, validated.

    Without overrides: `params.yaml` (what DVC tracks). With overrides: a standalone run,
    `conf/` composed with them, the same composition `dvc exp run -S` would make.
    """
    if overrides:
        return composed(overrides)
    if not params_file.exists():
        raise ConfigError(f"{params_file}: not found; run `python -m pipeline.params` to compose it")
    try:
        cfg = OmegaConf.load(params_file)
    except (YAMLError, OmegaConfBaseException) as exc:
        raise ConfigError(f"{shown(params_file)}: not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(cfg, DictConfig):
        raise ConfigError(f"{shown(params_file)}: expected a mapping of parameter groups")
    return validate(cfg, shown(params_file))


def container(node: object, resolve: bool = True) -> dict[str, Any]:
    """A parameter group (a DictConfig) as a plain dict with string keys, what stage code, jobs sent to
    workers and hashes take; a ConfigError when the node is not a mapping."""
    value = OmegaConf.to_container(node, resolve=resolve)
    if not isinstance(value, dict):
        raise ConfigError(f"expected a mapping of parameters, got {type(value).__name__}")
    return {str(key): item for key, item in value.items()}


def params_hash(cfg: DictConfig, keys: Sequence[str]) -> str:
    """Short content hash of the named parameter groups (dotted keys allowed)."""
    selected = {}
    for key in keys:
        value = OmegaConf.select(cfg, key)
        selected[key] = OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value
    canonical = json.dumps(selected, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:12]


def require(cfg: DictConfig, key: str) -> Any:
    """A parameter that must be set (a config node or a primitive), with a clear error naming it."""
    value = OmegaConf.select(cfg, key, default=None)
    if value is None:
        raise ConfigError(f"parameter {key!r} is missing")
    return value


def build_settings(cls: type[T], group: Mapping[str, Any], key: str, ignore: frozenset[str] = frozenset(),
                   **given: Any) -> T:
    """The settings dataclass `cls` from the config group `key` (`sim.params.build_dataclass`: each field
    converted and checked by its annotation); a wrong, missing or unknown key is a ConfigError naming it."""
    try:
        return build_dataclass(cls, group, ignore, key, **given)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
