# Intermediary goal, version 3 (ours, beyond thesis 4.5.3): every grid goes into an occupancy map in
# the odometry frame; the robot heads for the free direction on the map nearest to the goal.
defaults:
  - memory: map
  - _self_

name: v3
turn_step_deg: 10.0       # step of the search for a free direction around the goal direction
recovery_steps: 100       # steps (20 s at 5 Hz) without coming `progress` m closer to the goal: clear the map
progress: 0.3             # m
slow_speed: 0.3           # m/s while something lies on the map ahead
berth_detour_deg: 30.0    # the most extra turn from the goal taken to keep memory.berth: pass wide where it
                          # can, close only where it must
# MoveTowardsGoal (eq. 11, eq. 12)
speed: 0.35               # m/s cruise: more views per metre than 0.5 (measured: fewer collisions)
gain: 2.0                 # rad/s per rad of eq. 11 error
heading_gate_deg: 25.0    # rotate in place above this error
goal_tolerance: 0.3       # m, eq. 12 threshold
