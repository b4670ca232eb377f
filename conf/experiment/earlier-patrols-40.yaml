# @package _global_
# docs/experiments.md, "What the patrols bought": 40 patrol loops per family.
# The earlier setup (commit 3a4350d, 2026-12-13): head tilt 20 deg, 12 recordings per world, patrols at
# the drive's clearance 0.55, the constant lr 2e-4 for 20 x 300 batches, 20 loops per family.
robot:
  camera:
    pitch_deg: 20.0
acquire:
  bags_per_world: 12
  patrol:
    driver:
      memory:
        clearance: 0.55
    loops: 40
train:
  lr: 0.0002
  lr_schedule: constant
  epochs: 20
drive:
  loops:
    test: 20   # loops per family as in that run, which drove seeds 1000 * seed + k
