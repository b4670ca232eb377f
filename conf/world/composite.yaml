# More shape randomization for training (acquire.mixed): compounds of two or three convex parts (concave
# outlines, stepped silhouettes, sloping sides) beside boxes and cylinders, in assorted's look; a kind found
# in neither the validation family (novel) nor the test family (unknown).
defaults:
  - obstacles: default   # the size distributions, shared by every family
  - _self_

family: composite
arena_size: 14.0
obstacle_count: [10, 14]
wall_height: 1.5          # m, arena walls
min_gap: 1.0              # m kept between obstacles and to the walls
shadows: true             # TinyRenderer shadow pass (+~0.7 ms per frame)
randomize:
  floor: true
  walls: true
  obstacles: true
  light: true
