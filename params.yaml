world:
  family: dense
  arena_size: 14.0
  obstacle_count:
  - 12
  - 18
  randomize:
    floor: true
    walls: true
    obstacles: true
    light: true
robot:
  name: tiago
  diameter: 0.54
  max_linear: 0.5
  max_angular: 1.0
  camera:
    width: 80
    height: 64
    hfov_deg: 58.0
    height_m: 1.0
    pitch_deg: 20.0
    near: 0.05
    far: 12.0
    noise_std: 0.0
    rate_hz: 10.0
  laser:
    beams: 666
    fov_deg: 220.0
    range_min: 0.05
    range_max: 10.0
    height_m: 0.1
    mount_yaw: 0.0
    noise_std: 0.01
    rate_hz: 10.0
  odometry:
    rate_hz: 20.0
    linear_noise: 0.01
    angular_noise: 0.01
    yaw_drift: 0.002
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
acquire:
  bags: 240
  bags_per_world: 12
  workers: 0
  heldout:
    family: unknown
    bags: 36
  recording_distance: 3.0
  safe_d: 0.45
  margin: 0.3
  empty_every: 5
  turn_deg:
  - 60.0
  - 150.0
  speed: 0.5
  timeout_s: 40.0
extract:
  input_dir: data/bags
  distance: 3.0
  positions: 16
  spacing: linear
  ranges: 5
  span_deg: 58.0
  threshold: 1.0
  tolerance:
    forward: 0.1
    lateral: 0.15
    heading_deg: 10.0
  sync_tolerance_s: 0.06
  image_width: 80
  image_height: 64
  val_fraction: 0.2
  preview_frames: 12
model:
  name: lenet
  conv_channels:
  - 32
  - 64
  - 64
  dense_units:
  - 256
  dropout: 0.2
train:
  loss: bce
  lr: 0.0002
  batch_size: 64
  epochs: 12
  steps_per_epoch: 300
  device: auto
  threads: 2
  select_on: val_loss
  augment:
    flip: true
    color_gain: 0.15
    noise_std: 4.0
  lr_range_test: false
evaluate:
  bootstrap: 200
  roc_cells:
  - - 0
    - 2
  - - 4
    - 0
  - - 8
    - 2
  - - 12
    - 4
  sample_frames: 8
controller:
  name: v2
  rows: 8
  threshold: 0.5
drive:
  families:
  - sparse
  - dense
  - unknown
  seeds: 10
report:
  title: Self-supervised camera obstacle avoidance
seed: 7
