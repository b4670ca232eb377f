# Thesis batches 2-3: many shapes, sizes and colours, walls, a brick-wall-like obstacle.
defaults:
  - obstacles: default   # the size distributions, shared by every family
  - _self_

family: dense
arena_size: 14.0          # m, side of the square arena
obstacle_count: [12, 18]  # inclusive range, drawn per world
wall_height: 1.5          # m, arena walls
min_gap: 1.0              # m kept between obstacles and to the walls
shadows: true             # TinyRenderer shadow pass (+~0.7 ms per frame)
randomize:
  floor: true             # floor texture and colour per world
  walls: true             # wall texture and colour per world
  obstacles: true         # obstacle colours and textures
  light: true             # light direction and strength per world
