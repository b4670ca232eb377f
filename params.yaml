world:
  obstacles:
    post:
      fraction: 0.15
      radius:
      - 0.03
      - 0.08
    low:
      fraction: 0.15
      height:
      - 0.25
      - 0.45
    height:
    - 0.6
    - 1.4
    box:
    - 0.3
    - 1.0
    round:
    - 0.15
    - 0.5
    prism:
    - 0.25
    - 0.5
    prism_sides:
    - 3
    - 5
    - 6
    bar:
      length:
      - 0.6
      - 1.2
      width:
      - 0.15
      - 0.3
    wall:
      length:
      - 1.5
      - 3.5
      width:
      - 0.12
      - 0.2
      height:
      - 1.0
      - 1.3
    brick_wall:
      length:
      - 2.0
      - 4.0
      width:
      - 0.25
      - 0.25
      height:
      - 0.9
      - 1.3
  family: dense
  arena_size: 14.0
  obstacle_count:
  - 12
  - 18
  wall_height: 1.5
  min_gap: 1.0
  shadows: true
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
    pitch_deg: 35.0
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
    yaw_drift: 0.001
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
grid:
  distance: 3.0
  positions: 16
  spacing: linear
  ranges: 5
  span_deg: 58.0
  threshold: 1.0
loop:
  shape:
    side: 3.5
    waypoint_clearance: 0.8
    gap: 1.5
    distractors:
      sparse:
      - 0
      - 1
      dense:
      - 3
      - 5
      unknown:
      - 1
      - 3
      novel:
      - 1
      - 3
  control_hz: 5.0
  timeout_s: 150.0
  max_collisions: 1
acquire:
  patrol:
    driver:
      memory:
        enabled: true
        threshold: 0.45
        free_level: 0.2
        rows:
        - 0
        - 10
        cell: 0.1
        extent: 24.0
        hit: 1.0
        miss: 0.4
        occupied: 0.5
        bounds:
        - -2.0
        - 3.0
        clearance: 0.35
        camera_margin: 0.1
        berth: 0.0
        camera_berth: 0.2
        horizon: 1.5
        skip_blocked_row: true
      name: v3
      turn_step_deg: 10.0
      recovery_steps: 100
      progress: 0.3
      slow_speed: 0.3
      berth_detour_deg: 30.0
      speed: 0.35
      gain: 2.0
      heading_gate_deg: 25.0
      goal_tolerance: 0.3
    loops: 80
    families:
    - sparse
    - dense
    disturbance:
      rate: 0.0
      hold_s: 1.0
  bags: 400
  bags_per_world: 2
  workers: 0
  mixed:
    assorted:
      bags: 200
      obstacle_count:
      - 10
      - 14
  heldout:
    family: unknown
    bags: 60
  validation_family:
    family: novel
    bags: 40
  recording_distance: 3.0
  safe_d: 0.45
  margin: 0.3
  empty_every: 5
  turn_deg:
  - 60.0
  - 150.0
  speed: 0.5
  timeout_s: 40.0
  turn_speed: 1.0
  goal_tolerance: 0.02
  heading_tolerance: 0.01
  goal_slack: 0.2
  stop_distance: 0.05
extract:
  input_dir: data/bags
  min_valid_beam_fraction: 0.5
  tolerance:
    forward: 0.1
    lateral: 0.15
    heading_deg: 10.0
  sync_tolerance_s: 0.06
  image_width: 80
  image_height: 64
  val_fraction: 0.2
  preview_frames: 12
  chunk_frames: 256
model:
  name: resnet
  stem_channels: 16
  stage_channels:
  - 16
  - 32
  - 64
  blocks_per_stage: 2
  block: basic
  head_grid:
  - 4
  - 5
  dense_units: []
  dropout: 0.2
train:
  loss: bce
  lr: 0.001
  lr_schedule: cosine
  batch_size: 64
  epochs: 30
  steps_per_epoch: 300
  eval_batch_size: 128
  precision: fp32
  seed: null
  device: auto
  threads: 2
  select_on: val_auc
  validate_from: 0.5
  max_dataset_mib: 4096
  stream: auto
  shuffle_buffer_chunks: 16
  augment:
    flip: true
    hue_deg: 180.0
    color_gain: 0.15
    channel_mix: 0.05
    contrast: 0.2
    brightness: 15.0
    blur: 0.5
    noise_std: 4.0
    shift_x_px: 2.0
    shift_y_px: 1.0
    scale: 0.05
  lr_range_test: false
  lr_range:
    min_lr: 1.0e-06
    max_lr: 0.1
    steps: 150
evaluate:
  threads: 2
  batch_size: 512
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
  near_miss_rows: 2
controller:
  memory:
    enabled: true
    threshold: 0.35
    free_level: 0.2
    rows:
    - 0
    - 10
    cell: 0.1
    extent: 24.0
    hit: 1.0
    miss: 0.4
    occupied: 0.5
    bounds:
    - -2.0
    - 3.0
    clearance: 0.55
    camera_margin: 0.1
    berth: 0.0
    camera_berth: 0.2
    horizon: 1.5
    skip_blocked_row: false
  name: v3
  turn_step_deg: 10.0
  recovery_steps: 100
  progress: 0.3
  slow_speed: 0.3
  berth_detour_deg: 30.0
  speed: 0.35
  gain: 2.0
  heading_gate_deg: 25.0
  goal_tolerance: 0.3
drive:
  families:
  - sparse
  - dense
  - unknown
  validation_families:
  - sparse
  - dense
  - novel
  arms:
  - camera
  - oracle
  - blind
  loops:
    validation: 20
    validation_small: 20
    test: 50
    small: 20
    blind: 10
  oracle_loops:
    validation: 10
    validation_small: 0
    test: 30
    small: 10
  loop_obstacles:
    standard:
      post: 0.0
      low: 0.0
    small:
      post: 0.5
      low: 0.5
  workers: 0
  mirror_average: false
  pair_every: 5
  failures:
    head_on_deg: 30.0
    near_m: 1.0
    free_below: 0.5
    stuck_window_s: 20.0
    stuck_progress_m: 0.5
  prototype:
    empty_frames: 12
    rise: 0.5
    empty_limit: 0.5
    distances:
    - 1.2
    - 1.6
    - 2.0
    - 2.4
    - 2.8
    - 3.2
    - 3.6
    pass_distance_fraction: 0.8
    range_distances:
    - 1.5
    - 1.8
    range_bearing_deg: 14.0
    pass_auc: 0.75
    floor_families:
    - dense
    - sparse
    - assorted
    - novel
    - unknown
    floor_frames: 48
    floor_limit: 0.1
  video:
    family: dense
    fps: 10
    frames: 300
    height: 192
    bag_frames: 240
  bags: filmed
report:
  title: Self-supervised camera obstacle avoidance
  baseline: true
  checks:
    bottleneck_share: 0.5
    acquisition_efficiency: 0.7
    unknown_fraction: 0.3
    invalid_beam_fraction: 0.05
    positive_rate:
    - 0.02
    - 0.5
    trend_epochs: 3
    overfit_rise: 0.05
    underfit_drop: 0.05
executor:
  kind: local
paths:
  bags: data/bags
  dataset: data/dataset.h5
  model: data/model
  params_check: reports/params/valid.json
  reports:
    acquire: reports/acquire
    extract: reports/extract
    train: reports/train
    evaluate: reports/evaluate
    drive: reports/drive
  report:
    markdown: reports/report.md
    latex: reports/report.tex
    html: reports/report.html
    compare_markdown: reports/compare.md
    compare_latex: reports/compare.tex
seed: 7
