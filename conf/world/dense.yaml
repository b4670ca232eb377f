# Thesis batches 2-3: many shapes, sizes and colours, walls, a brick-wall-like obstacle.
family: dense
arena_size: 14.0          # m, side of the square arena
obstacle_count: [12, 18]  # inclusive range, drawn per world
randomize:
  floor: true             # floor texture and colour per world
  walls: true             # wall texture and colour per world
  obstacles: true         # obstacle colours and textures
  light: true             # light direction and strength per world
