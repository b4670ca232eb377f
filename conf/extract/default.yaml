# Labels from laser + odometry (thesis 4.2, eq. 8-9).
input_dir: data/bags
distance: ${acquire.recording_distance}   # D of eq. 8
positions: 16             # P
spacing: linear           # linear (eq. 8) | dense_near: d_k = D (k/(P-1))^2, packed near the robot
ranges: 5                 # R
span_deg: ${robot.camera.hfov_deg}        # angular span split into R ranges
threshold: 1.0            # metres: a range is 1 when a beam reads <= threshold, or -inf (< range_min)
# A range with no obstacle beam is 0 (free) only when at least this fraction of its beams read valid
# (REP 117: +inf or within [range_min, range_max]; NaN and readings outside are invalid), else unknown.
# 0.5: a free label claims the whole range clear, so most of it must have been seen; the majority
# tolerates a few dropouts (glass, dark surfaces) yet masks a dead laser or a range it mostly cannot see.
min_valid_beam_fraction: 0.5
tolerance:
  forward: 0.1            # |dx - d_k| <= forward
  lateral: 0.15           # |dy| <= lateral
  heading_deg: 10.0       # |dtheta| <= heading
sync_tolerance_s: 0.06    # camera <-> scan/odometry nearest-in-time match
image_width: 80
image_height: 64
val_fraction: 0.2
preview_frames: 12
