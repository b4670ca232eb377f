# The waypoint loops (thesis Fig. 15): the drive stage evaluates the controllers on them, the acquire
# stage's patrols record loops of the same kind (other seeds), so training sees the views of a drive.
shape:                    # four waypoints, obstacles on the path
  side: 3.5               # m, side of the square loop
  waypoint_clearance: 0.8 # m from any obstacle to a waypoint
  gap: 1.5                # m kept between obstacles, and from distractors to the straight legs
  distractors:            # extra obstacles beside the loop (inclusive range) per family
    sparse: [0, 1]
    dense: [3, 5]
    unknown: [1, 3]
    novel: [1, 3]
control_hz: 5.0           # control steps per simulated second (one camera frame each)
timeout_s: 150.0          # simulated seconds for one lap
max_collisions: 1         # an episode ends at its first collision: success means none
