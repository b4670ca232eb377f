# Thesis batch 1: few obstacles.
family: sparse
arena_size: 14.0
obstacle_count: [4, 6]
randomize:
  floor: true
  walls: true
  obstacles: true
  light: true
