# @package _global_
# Twice the assorted training worlds, 400 bags in 200 worlds (docs/experiments.md "More assorted worlds").
acquire:
  mixed:
    assorted:
      bags: 400
