# @package _global_
# The default run: `dvc repro` on a 2-core laptop in about 15 minutes. No deltas.
