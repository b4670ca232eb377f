# @package _global_
# docs/experiments.md, "What the camera gets wrong": + empty runs back (today's data, the constant lr 2e-4 for 20 epochs,
# mirror averaging on).
train:
  lr: 0.0002
  lr_schedule: constant
  epochs: 20
drive:
  mirror_average: true
