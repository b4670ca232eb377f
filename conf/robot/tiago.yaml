# TIAGo-like base: diff drive, head camera (Xtion), base laser (Hokuyo-like), wheel odometry.
name: tiago
diameter: 0.54
max_linear: 0.5         # m/s
max_angular: 1.0        # rad/s
camera:
  width: 80
  height: 64
  hfov_deg: 58.0
  height_m: 1.0
  # 80x64 with hfov 58 deg gives vfov 47.8 deg. 1 m up and pitched 35 deg down (TIAGo's head
  # tilts), the bottom row meets the floor at height / tan(pitch + vfov/2) = 0.60 m and the top
  # row at 5.1 m, beyond the labels' reach (D + threshold = 4 m). At 20 deg the floor began at
  # 1.04 m, so an obstacle within the row-0 threshold (1 m) never showed where it stands; 35 deg
  # raised the drives' row-0 AUC from 0.88 to 0.96 (sparse, docs/experiments.md "What the camera gets wrong").
  pitch_deg: 35.0
  near: 0.05
  far: 12.0
  noise_std: 0.0        # per-pixel Gaussian noise, in 0..255 units
  rate_hz: 10.0
laser:
  beams: 666
  fov_deg: 220.0
  range_min: 0.05
  range_max: 10.0
  height_m: 0.1
  mount_yaw: 0.0        # rad; laser frame yaw in base frame (bags with /tf_static override it)
  noise_std: 0.01       # m
  rate_hz: 10.0
odometry:
  rate_hz: 20.0
  # Drift: multiplicative noise on each step's travelled distance and rotation.
  linear_noise: 0.01    # fraction of distance
  angular_noise: 0.01   # fraction of rotation
  yaw_drift: 0.001      # rad per metre travelled (true path bends 0.8 cm off line over 4 m)
topics:
  image: /xtion/rgb/image_raw
  scan: /scan_raw
  odom: /mobile_base_controller/odom
  ground_truth: /ground_truth_odom
  tf_static: /tf_static
frames:
  base: base_footprint
  odom: odom
  world: map
  camera: xtion_rgb_optical_frame
  laser: base_laser_link
