# @package _global_
# docs/experiments.md, "What the camera gets wrong": the same model as "empty runs back", no mirror averaging;
# docs/experiments.md, "The training schedule": the constant 2e-4 for 20 epochs (today's data).
train:
  lr: 0.0002
  lr_schedule: constant
  epochs: 20
