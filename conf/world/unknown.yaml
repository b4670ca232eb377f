# Shapes, colours and textures that never occur in `sparse` or `dense` (thesis 4.4.3).
defaults:
  - obstacles: default   # the size distributions, shared by every family
  - _self_

family: unknown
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
