# @package _global_
# Thesis final batch (5.3, model 49): D = 4 m, 31 positions, 5 ranges, 15 epochs x 1000 steps.
acquire:
  recording_distance: 4.0
  bags: 180
extract:
  positions: 31
  ranges: 5
train:
  loss: mse
  epochs: 15
  steps_per_epoch: 1000
