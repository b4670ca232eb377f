#!/usr/bin/env bash
# The test command: set-up, lint (ruff, import layers, mypy), then the whole suite (unit + DVC integration).
set -euo pipefail
cd "$(dirname "$0")/.."
# With Ray, so tests/test_ray_executor.py runs the executor on a real local Ray.
EXTRAS="${EXTRAS:-dev,ray}" bash scripts/setup.sh
.venv/bin/ruff check .
# The layer rules of pyproject.toml's [tool.importlinter] (sim standalone, stages on top, runtime below).
.venv/bin/lint-imports
# The type checker on pipeline/ and sim/ (settings and the untyped libraries: pyproject.toml's [tool.mypy]).
.venv/bin/mypy
# pytest exits 5 when it collects no test: that must fail, and it does under `set -e`.
.venv/bin/python -m pytest "$@"
