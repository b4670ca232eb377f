"""Entry point shared by the stages: parameters in, one clear line and an exit code on failure."""

from __future__ import annotations

import sys
from collections.abc import Callable

from omegaconf import DictConfig

from pipeline import config
from pipeline.errors import PipelineError


def run_stage(name: str, stage: Callable[[DictConfig], None]) -> None:
    """Run `stage` with the parameters of `params.yaml` or of the Hydra overrides in argv."""
    try:
        stage(config.load(sys.argv[1:]))
    except PipelineError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        raise SystemExit(130) from None
