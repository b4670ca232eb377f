# @package _global_
# The augmentation before issue 15: flip, per-channel gain and noise only; the photometric (channel mix,
# contrast, brightness, blur) and geometric (shift, zoom) parts off, to measure what they add.
train:
  augment:
    channel_mix: 0.0
    contrast: 0.0
    brightness: 0.0
    blur: 0.0
    shift_x_px: 0.0
    shift_y_px: 0.0
    scale: 0.0
