# Obstacle sizes in metres, each range [lo, hi] drawn uniformly; every family draws its own shapes from
# them (sim/obstacles.py), so a family recorded beside the training one (acquire.heldout, mixed,
# validation_family) has the same sizes. Each obstacle is first drawn as a post, a low obstacle (their
# fractions) or else a standing one of the family's shapes.
post:                     # thin and full height: poles, table and chair legs
  fraction: 0.15
  radius: [0.03, 0.08]    # footprint radius (half-width); a 6 cm post spans ~3 columns of 80x64 at 1.5 m
low:                      # the family's compact shapes, low: stools, crates, boxes on the floor
  fraction: 0.15
  height: [0.25, 0.45]    # above both lasers (0.1, 0.19 m); the camera sees 0.25 m up at safe_d 0.45 m
height: [0.6, 1.4]        # standing obstacles and posts: in view at safe_d (the camera sees 0.25-0.91 m up)
box: [0.3, 1.0]           # each side of boxes (and of stacked boxes' base)
round: [0.15, 0.5]        # radius of cylinders, tiered cylinders, cones and domes
prism: [0.25, 0.5]        # circumradius of prisms
prism_sides: [3, 5, 6]    # drawn among these
bar:                      # plus and ell bars; gates (length across, width deep)
  length: [0.6, 1.2]
  width: [0.15, 0.3]
wall:                     # dense's walls
  length: [1.5, 3.5]
  width: [0.12, 0.2]
  height: [1.0, 1.3]
brick_wall:               # dense's brick wall (one per world)
  length: [2.0, 4.0]
  width: [0.25, 0.25]
  height: [0.9, 1.3]
