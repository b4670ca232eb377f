# @package _global_
# Smallest run that exercises every stage (CI, integration test).
acquire:
  bags: 4
  bags_per_world: 2
  heldout:
    bags: 2
  validation_family:
    bags: 2
  mixed:
    assorted:
      bags: 0             # the tiny run records the training family alone (tests count its bags)
  patrol:
    loops: 1
    families: [sparse]
train:
  epochs: 2
  steps_per_epoch: 5
drive:
  loops:
    validation: 1
    validation_small: 1
    test: 1
    small: 1
    blind: 1
