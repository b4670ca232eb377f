"""Loads the run's parameters: `params.yaml` by default, or `conf/` composed with Hydra overrides.

`python -m pipeline.config` rewrites `params.yaml` from `conf/` exactly as `dvc exp run` does.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from pipeline.errors import ConfigError

PROJECT_ROOT = Path(__file__).resolve().parent.parent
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


def load(overrides: Sequence[str] = (), params_file: Path = PARAMS_FILE) -> DictConfig:
    """The parameters a stage runs with.

    Without overrides: `params.yaml` (what DVC tracks). With overrides: a standalone run,
    `conf/` composed with them, the same composition `dvc exp run -S` would make.
    """
    if overrides:
        return compose(overrides)
    if not params_file.exists():
        raise ConfigError(f"{params_file}: not found; run `python -m pipeline.config` to compose it")
    return OmegaConf.load(params_file)


def params_hash(cfg: DictConfig, keys: Sequence[str]) -> str:
    """Short content hash of the named parameter groups (dotted keys allowed)."""
    selected = {}
    for key in keys:
        value = OmegaConf.select(cfg, key)
        selected[key] = OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value
    canonical = json.dumps(selected, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:12]


def require(cfg: DictConfig, key: str) -> object:
    """A parameter that must be set, with a clear error naming it."""
    value = OmegaConf.select(cfg, key, default=None)
    if value is None:
        raise ConfigError(f"parameter {key!r} is missing")
    return value


def main(argv: Sequence[str] | None = None) -> None:
    overrides = list(sys.argv[1:] if argv is None else argv)
    PARAMS_FILE.write_text(OmegaConf.to_yaml(compose(overrides)), encoding="utf-8")
    print(f"wrote {PARAMS_FILE.relative_to(PROJECT_ROOT)}")


if __name__ == "__main__":
    main()
