#!/usr/bin/env bash
# Creates .venv (Python 3.11) when missing and installs the project with the extras EXTRAS names
# (comma-separated, default `dev`; `EXTRAS=dev,ray` adds Ray for executor=ray, as scripts/test.sh does).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3.11}"
EXTRAS="${EXTRAS:-dev}"
if [[ ! "$EXTRAS" =~ ^[a-z0-9_-]+(,[a-z0-9_-]+)*$ ]]; then
  echo "setup.sh: EXTRAS=$EXTRAS: expected extras of pyproject.toml, comma-separated (e.g. dev,ray)" >&2
  exit 1
fi
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
# The stamp names what was installed: pyproject.toml and the extras (another EXTRAS installs again).
stamp=.venv/.installed-$({ cat pyproject.toml; echo "extras=$EXTRAS"; } | sha256sum | cut -c1-16)
if [ ! -f "$stamp" ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  # torch is pinned in pyproject.toml (2.13.0, the CPU build found on this machine's disk).
  .venv/bin/python -m pip install --quiet -e ".[$EXTRAS]"
  rm -f .venv/.installed-* && touch "$stamp"
fi
