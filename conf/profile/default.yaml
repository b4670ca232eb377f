# @package _global_
# The default run: `dvc repro` in about 25 minutes on an idle 2-core machine (measured 2026-12-13). No deltas.
