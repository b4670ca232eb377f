"""The `params` stage and command: `python -m pipeline.params check` validates `params.yaml` (the first
stage of dvc.yaml, so a bad value fails before DVC removes any output); `python -m pipeline.params
[overrides]` recomposes `params.yaml` from `conf/` exactly as `dvc exp run` does, and refuses to write an
invalid one."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from pipeline.runtime import config
from pipeline.runtime.atomic import atomic_write_text
from pipeline.runtime.cli import run_stage
from pipeline.runtime.config_schema import CHECK_SCHEMA


def write_params(cfg: DictConfig) -> None:
    """`params.yaml` from a composition that validated."""
    atomic_write_text(config.PARAMS_FILE, OmegaConf.to_yaml(cfg))
    print(f"wrote {config.shown(config.PARAMS_FILE)}")


def write_check(cfg: DictConfig) -> None:
    """The stage's output, `paths.params_check`: the same bytes for every valid params.yaml, so no stage
    re-runs for it."""
    marker = Path(cfg.paths.params_check)
    atomic_write_text(marker, json.dumps({"valid": True, "schema": CHECK_SCHEMA}) + "\n")


def main(argv: Sequence[str] | None = None) -> None:
    args = list(sys.argv[1:] if argv is None else argv)
    if args == ["check"]:
        run_stage("params", write_check, load=lambda: config.load([], config.PARAMS_FILE))
    else:
        run_stage("params", write_params, load=lambda: config.composed(args))


if __name__ == "__main__":
    main()
