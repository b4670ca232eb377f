# @package _global_
# Thesis final batch (5.3, models 47-49/62): D = 4 m, 31 intermediary positions, 5 laser ranges,
# about 13,840 images (180 bags of ~80 frames at 20 frames/m), safe_d 0.35 (batch 3: the smallest
# value without collisions), mean squared error, lr 2e-4, batch 64, 15 epochs x 1000 steps, its LeNet.
defaults:
  - override /model: lenet
acquire:
  recording_distance: 4.0
  safe_d: 0.35
  bags: 180
  mixed:
    assorted:
      bags: 0             # the thesis recorded its own families only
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
  select_on: val_loss     # the thesis judges its runs by the validation loss curve (4.3.4)
  validate_from: 0.0      # after every epoch: at a constant rate the best epoch can come early
  augment:                # the thesis names no augmentation: the recorded frames as they are
    flip: false
    hue_deg: 0.0
    color_gain: 0.0
    channel_mix: 0.0
    contrast: 0.0
    brightness: 0.0
    blur: 0.0
    noise_std: 0.0
    shift_x_px: 0.0
    shift_y_px: 0.0
    scale: 0.0
