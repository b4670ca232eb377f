# Intermediary goal, version 2 (thesis 4.5.3): threshold on the lower (nearest) rows; when exceeded,
# slow down and let the column means choose the side of the intermediary goal.
defaults:
  - memory: map            # the occupancy map keeps what left the view on the way
  - _self_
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
