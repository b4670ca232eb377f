# Intermediary goal, version 1 (thesis 4.5.3): reactions to the eight greenlight combinations.
name: v1
threshold: 0.5            # zone mean above it = obstacle in the zone (eq. 13)
max_detour_deg: 120.0     # a detour leading farther from the goal direction switches side
side_threshold: 0.3       # True,False,True: columns beside the mid above it = gap too narrow
distance: 1.0             # m from the robot to the intermediary goal
small_deg: 35.0           # obstacle at one edge
large_deg: 60.0           # obstacle at one edge and the middle (or the middle only)
around_deg: 90.0          # everything blocked: could be a wall
# MoveTowardsGoal (eq. 11, eq. 12)
speed: 0.4
gain: 1.5
heading_gate_deg: 25.0
goal_tolerance: 0.3
