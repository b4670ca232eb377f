# Closed-loop avoidance (thesis 4.5) on waypoint loops, and the simulation prototype tests (4.4.3).
# The loops' shape and limits are the `loop` group (conf/loop), the laser oracle's grid the `grid` group.
families: [sparse, dense, unknown]
seeds: 40                 # loops per family, each driven by camera, oracle and blind (20: one loop is 5 points)
workers: 0                # episode processes; 0 = one per core (results do not depend on it)
mirror_average: false     # camera: each frame's prediction averaged with its mirror's (measured: no gain,
                          # docs/experiments.md "The training schedule")
pair_every: 5             # camera steps between (prediction, laser grid) pairs for the unknown test
prototype:
  empty_frames: 12        # views of an empty arena
  rise: 0.5               # probability at which a row counts as rising (distances test)
  empty_limit: 0.5        # 95 % of empty views must stay below this in every cell
  distances: [1.2, 1.6, 2.0, 2.4, 2.8, 3.2, 3.6]   # m, post surface straight ahead
  pass_distance_fraction: 0.8                      # share of distances within two rows
  range_distances: [1.5, 1.8]                      # m, post left / centre / right
  range_bearing_deg: 14.0                          # left/right posts: within the labels' reach
  pass_auc: 0.75          # unknown family: pooled-cell AUC vs the laser grid
video:
  family: dense           # the camera episode shown in drive.mp4 (its first seed)
  fps: 10
  frames: 300             # at most, evenly subsampled
  height: 192             # px per panel (frames upscaled)
  bag_frames: 240         # bag_predictions.mp4: frames from the first bags
