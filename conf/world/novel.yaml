# The validation family: obstacle kinds found neither in sparse/dense nor in unknown (cones, domes,
# gates, stacked boxes) in their own palette and textures; recorded for the `val` split
# (acquire.validation_family), never trained on.
defaults:
  - obstacles: default   # the size distributions, shared by every family
  - _self_

family: novel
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
