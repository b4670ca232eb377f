#!/usr/bin/env bash
# The main job: set-up, then the default pipeline end to end through DVC.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
dvc repro "$@"
