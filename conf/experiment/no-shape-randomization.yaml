# @package _global_
# The default before issue 15's shape and colour randomization: no assorted training family, no hue
# rotation (docs/experiments.md "Shape and colour randomization").
acquire:
  mixed:
    assorted:
      bags: 0
train:
  augment:
    hue_deg: 0.0
