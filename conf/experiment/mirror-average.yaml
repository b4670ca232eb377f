# @package _global_
# docs/experiments.md, "The training schedule": mirror averaging with the default model.
drive:
  mirror_average: true
