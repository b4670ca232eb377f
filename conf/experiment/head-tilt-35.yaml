# @package _global_
# docs/experiments.md, "What the camera gets wrong": + head tilt 35 deg instead of 20 (no empty runs).
# empty_every 0 stands in for the bug of the time (fixed); constant lr 2e-4, 20 epochs, mirror averaging on.
train:
  lr: 0.0002
  lr_schedule: constant
  epochs: 20
drive:
  mirror_average: true
acquire:
  empty_every: 0
