# @package _global_
# The default's 40 epochs in bf16 (docs/performance.md): 1.3x faster training, small-obstacle validation
# loops 0.25 against the default's 0.34.
train:
  precision: auto
