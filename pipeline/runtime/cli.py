"""Entry point shared by the stages: parameters in, one clear line and an exit code on failure.

Expected failures (a `PipelineError`: bad input, bad parameters; an `OSError`: disk full, permissions,
a missing file) print one line naming the file and the reason and exit 1. Anything else is a bug: its
traceback is printed, followed by a line that says so.
"""

from __future__ import annotations

import sys
import traceback
from collections.abc import Callable

from omegaconf import DictConfig

from pipeline.runtime import config
from pipeline.runtime.errors import PipelineError


def describe_os_error(exc: OSError) -> str:
    """`<file>: <reason>` for an OSError, with both files of a failed rename or copy."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    files = [str(name) for name in (exc.filename, exc.filename2) if name is not None]
    return f"{' -> '.join(files)}: {reason}" if files else reason


def run_stage(name: str, stage: Callable[[DictConfig], None],
              load: Callable[[], DictConfig] | None = None) -> None:
    """Run `stage` with the parameters `load` gives; by default those of `params.yaml` or of the Hydra
    overrides in argv."""
    try:
        stage(load() if load is not None else config.load(sys.argv[1:]))
    except PipelineError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    except OSError as exc:
        print(f"{name}: error: {describe_os_error(exc)}", file=sys.stderr)
        raise SystemExit(1) from None
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    except Exception:
        traceback.print_exc()
        print(f"{name}: internal error: this is a bug, please report it with the traceback above",
              file=sys.stderr)
        raise SystemExit(2) from None
