# Intermediary goal, version 2 (thesis 4.5.3): threshold on the lower (nearest) rows; when exceeded,
# slow down and let the column means choose the side of the intermediary goal.
name: v2
rows: 8                   # nearest rows whose per-column mean is held against the threshold
threshold: 0.5
max_detour_deg: 120.0     # a detour leading farther from the goal direction switches side
slow_speed: 0.3           # m/s while the near rows exceed the threshold
near: [65.0, 0.9]         # deg, m: sharp intermediary goal (an outer range is blocked)
far: [35.0, 1.6]          # deg, m: wide pass (both outer ranges free, Fig. 21 right)
wall_deg: 90.0            # every range blocked: could be a wall
# MoveTowardsGoal (eq. 11, eq. 12)
speed: 0.5                # m/s cruise
gain: 2.0                 # rad/s per rad of eq. 11 error
heading_gate_deg: 25.0    # rotate in place above this error; below the detour angles
goal_tolerance: 0.3       # m, eq. 12 threshold for goals and intermediary goals
memory:                   # obstacles seen recently, in odometry coordinates: they still block once out of view
  threshold: 0.35         # a cell above it places a point: the edge ranges rarely reach 0.5
  steps: 40               # grids remembered (8 s at 5 Hz); 0 = no memory
  rows: [2, 10]           # rows that place points: nearer ones lie out of view, farther see the walls
  clearance: 0.45         # m either side of the path: robot radius plus the points' error
  horizon: 1.5            # m of path checked; a memory detour's intermediary goal lies this far
