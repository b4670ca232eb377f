# TurtleBot 4 (Lite) as in the real bag ../shared/real-bags/turtlebot4_scan_odom: diff drive,
# OAK-D (Lite) RGB preview stream, RPLIDAR A1 (360 deg, 720 beams), wheel odometry.
name: turtlebot4
diameter: 0.34
max_linear: 0.31        # m/s, the TurtleBot 4's top speed
max_angular: 1.9        # rad/s
camera:
  width: 250            # /oakd/rgb/preview/image_raw default preview size
  height: 250
  hfov_deg: 69.0        # OAK-D RGB sensor
  height_m: 0.25
  pitch_deg: 0.0
  near: 0.05
  far: 12.0
  noise_std: 0.0
  rate_hz: 15.0
laser:
  beams: 720
  fov_deg: 360.0
  range_min: 0.15
  range_max: 12.0
  height_m: 0.19
  mount_yaw: 1.5707963  # rad; rplidar_link is turned 90 deg in base_link (the bag's /tf_static)
  noise_std: 0.01
  rate_hz: 7.7          # 357 scans in 46 s
odometry:
  rate_hz: 20.0
  linear_noise: 0.01
  angular_noise: 0.01
  yaw_drift: 0.002
topics:
  image: /oakd/rgb/preview/image_raw
  scan: /scan
  odom: /odom
  ground_truth: /ground_truth_odom   # simulator only; real bags have none
  tf_static: /tf_static
frames:
  base: base_link
  odom: odom
  world: map
  camera: oakd_lite_rgb_camera_optical_frame
  laser: rplidar_link
