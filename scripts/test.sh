#!/usr/bin/env bash
# The test command: set-up, lint, then the whole suite (unit + the DVC integration test).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check .
# pytest exits 5 when it collects no test: that must fail, and it does under `set -e`.
.venv/bin/python -m pytest "$@"
