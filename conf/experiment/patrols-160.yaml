# @package _global_
# docs/experiments.md, "The training schedule": 160 patrol loops per family with the default schedule.
acquire:
  patrol:
    loops: 160
