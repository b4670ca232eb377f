# The label grid (thesis 4.2, eq. 8-9): P distances ahead x R angular ranges. Extract labels the dataset
# on it, the acquire stage's patrol driver and the drive stage's laser oracle see the same grid.
distance: ${acquire.recording_distance}   # D of eq. 8
positions: 16             # P
spacing: linear           # linear (eq. 8) | dense_near: d_k = D (k/(P-1))^2, packed near the robot
ranges: 5                 # R
span_deg: ${robot.camera.hfov_deg}        # angular span split into R ranges
threshold: 1.0            # metres: a range is 1 when a beam reads <= threshold, or -inf (< range_min)
