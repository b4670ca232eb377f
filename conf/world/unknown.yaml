# Shapes, colours and textures that never occur in `sparse` or `dense` (thesis 4.4.3).
family: unknown
arena_size: 14.0
obstacle_count: [10, 14]
randomize:
  floor: true
  walls: true
  obstacles: true
  light: true
