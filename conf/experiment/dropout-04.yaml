# @package _global_
# docs/experiments.md, "The training schedule": dropout 0.4 instead of 0.2.
model:
  dropout: 0.4
