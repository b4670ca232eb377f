# Shape randomization for training (acquire.mixed): irregular convex prisms and touching groups of
# cylinders beside boxes and cylinders, in the known hues with patterns of its own; kinds found in neither
# the validation family (novel) nor the test family (unknown).
defaults:
  - obstacles: default   # the size distributions, shared by every family
  - _self_

family: assorted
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
