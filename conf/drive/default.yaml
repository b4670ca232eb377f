# Closed-loop avoidance (thesis 4.5) on waypoint loops, and the simulation prototype tests (4.4.3).
# The loops' shape and limits are the `loop` group (conf/loop), the laser oracle's grid the `grid` group.
# Four disjoint loop sets, each from its own seed stream (sim/rollout/scenarios.py loop_seed): validation
# loops and their small-obstacle twins, what models and controllers may be chosen on; test loops and
# small-obstacle loops, only reported.
families: [sparse, dense, unknown]             # test loops: the known families and the held-out one
validation_families: [sparse, dense, novel]    # validation loops: never the held-out (test) family
arms: [camera, oracle, blind]  # the model; the laser grid (upper bound); no sensor (lower bound, must be 0)
# The laptop plan: sized to the default run's time (docs/performance.md). Telling two models apart needs
# hundreds of loops per family (a Wilson half-width of 0.045 near 0.95 takes 100): `+experiment=
# thorough-drive`, on a Ray cluster where there is one (docs/scaling.md "Running on a Ray cluster").
loops:                    # per family, all driven by the camera
  validation: 20
  validation_small: 20    # the validation families' loops of thin posts and low obstacles
  test: 50
  small: 20               # the test families' loops of thin posts and low obstacles
  blind: 10               # the first test loops, driven blind
oracle_loops:             # the first loops of each set (at most drive.loops), driven by the oracle too
  validation: 10
  validation_small: 0     # none: the oracle closed all 30 small test loops it drove (docs/performance.md)
  test: 30
  small: 10
loop_obstacles:           # shares of thin posts and low obstacles among the loops' obstacles (the worlds'
                          # own shares, for training, are world.obstacles; the other sizes are the world's)
  standard: {post: 0.0, low: 0.0}   # validation and test loops: standing obstacles, the thesis' kind
  small: {post: 0.5, low: 0.5}      # small-obstacle loops: every obstacle a post or a low one
workers: 0                # episode processes; 0 = one per core (results do not depend on it)
mirror_average: false     # camera: each frame's prediction averaged with its mirror's (measured: no gain,
                          # docs/experiments.md "The training schedule")
pair_every: 5             # camera steps between (prediction, laser grid) pairs for the unknown test
failures:                 # the classes of failed episodes (reports/drive/failures.csv)
  head_on_deg: 30.0       # a contact within this of the direction of travel is head on, else a side swipe
  near_m: 1.0             # camera collisions: grid rows up to this distance are the near rows...
  free_below: 0.5         # ...misjudged when the oracle had the obstacle there and the camera read < this
  stuck_window_s: 20.0    # a timeout is stuck when over its last 20 s...
  stuck_progress_m: 0.5   # ...the robot got less than this far
prototype:
  empty_frames: 12        # views of an empty arena
  rise: 0.5               # probability at which a row counts as rising (distances test)
  empty_limit: 0.5        # 95 % of empty views must stay below this in every cell
  distances: [1.2, 1.6, 2.0, 2.4, 2.8, 3.2, 3.6]   # m, post surface straight ahead
  pass_distance_fraction: 0.8                      # share of distances within two rows
  range_distances: [1.5, 1.8]                      # m, post left / centre / right
  range_bearing_deg: 14.0                          # left/right posts: within the labels' reach
  pass_auc: 0.75          # unknown family: pooled-cell AUC vs the laser grid
  floor_families: [dense, sparse, assorted, novel, unknown]  # empty floors of each family's look: training,
                                                             # validation and test families
  floor_frames: 48        # views per family, each in its own obstacle-free arena (another floor)
  floor_limit: 0.1        # pass when in every family at most this share of views puts a false obstacle on the
                          # map (a cell of the map's rows above its threshold: controller.memory)
video:
  family: dense           # the camera episode shown in drive.mp4 (its first test loop)
  fps: 10
  frames: 300             # at most, evenly subsampled
  height: 192             # px per panel (frames upscaled)
  bag_frames: 240         # bag_predictions.mp4: frames from the first bags
bags: filmed              # episodes as MCAP bags for Foxglove in reports/drive/episodes/: filmed (drive.mp4's),
                          # all (every episode of every arm; ~40 kB a camera step, <= 30 MB an episode), none
