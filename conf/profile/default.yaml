# @package _global_
# The default run (`dvc repro`; its time: docs/experiments.md "Stage times of the default run"). No deltas.
