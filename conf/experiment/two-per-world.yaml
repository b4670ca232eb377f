# @package _global_
# docs/experiments.md, "What the camera gets wrong": + 2 recordings per world instead of 12.
# Then a bug recorded no empty run in worlds smaller than empty_every (fixed); empty_every 0 stands in for it.
robot:
  camera:
    pitch_deg: 20.0
acquire:
  bags_per_world: 2
  patrol:
    driver:
      memory:
        clearance: 0.35
  empty_every: 0
train:
  lr: 0.0002
  lr_schedule: constant
  epochs: 20
drive:
  loops:
    test: 40   # loops per family as in that run, which drove seeds 1000 * seed + k
  mirror_average: true
