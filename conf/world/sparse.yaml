# Thesis batch 1: few obstacles.
defaults:
  - obstacles: default   # the size distributions, shared by every family
  - _self_

family: sparse
arena_size: 14.0
obstacle_count: [4, 6]
wall_height: 1.5          # m, arena walls
min_gap: 1.0              # m kept between obstacles and to the walls
shadows: true             # TinyRenderer shadow pass (+~0.7 ms per frame)
randomize:
  floor: true
  walls: true
  obstacles: true
  light: true
