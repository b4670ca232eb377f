# @package _global_
# The former default's 40 epochs in bf16 (docs/performance.md): 1.3x faster training, small-obstacle
# validation loops 0.25 against that default's 0.34.
train:
  epochs: 40
  precision: auto
