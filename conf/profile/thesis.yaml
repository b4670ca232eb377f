# @package _global_
# Thesis final batch (5.3, models 47-49/62): D = 4 m, 31 intermediary positions, 5 laser ranges,
# about 13,840 images (180 bags of ~80 frames at 20 frames/m), safe_d 0.35 (batch 3: the smallest
# value without collisions), mean squared error, lr 2e-4, batch 64, 15 epochs x 1000 steps.
acquire:
  recording_distance: 4.0
  safe_d: 0.35
  bags: 180
grid:
  positions: 31
  ranges: 5
train:
  loss: mse
  lr: 0.0002
  lr_schedule: constant
  batch_size: 64
  epochs: 15
  steps_per_epoch: 1000
