# @package _global_
# The default run (`dvc repro`; its time and where it goes: docs/performance.md). No deltas.
