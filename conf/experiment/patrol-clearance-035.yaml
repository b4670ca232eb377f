# @package _global_
# docs/experiments.md, "What the camera gets wrong": patrols driven at clearance 0.35 instead of 0.55 (mirror averaging on).
# The previous default otherwise: head tilt 20 deg, 12 recordings per world, constant lr 2e-4, 20 epochs.
robot:
  camera:
    pitch_deg: 20.0
acquire:
  bags_per_world: 12
  patrol:
    driver:
      memory:
        clearance: 0.35
train:
  lr: 0.0002
  lr_schedule: constant
  epochs: 20
drive:
  loops:
    test: 40   # loops per family as in that run, which drove seeds 1000 * seed + k
  mirror_average: true
