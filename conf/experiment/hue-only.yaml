# @package _global_
# The hue rotation without the assorted training family (docs/experiments.md "Shape and colour
# randomization").
acquire:
  mixed:
    assorted:
      bags: 0
