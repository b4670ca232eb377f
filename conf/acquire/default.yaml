# Acquisition state machine (thesis 4.1.3-4.1.6) and the stage around it.
defaults:
  - /controller@patrol.driver: v3   # the patrols' driver, pinned: sweeping `controller` re-records nothing
  - _self_

bags: 400                 # recordings of the training family (world group)
bags_per_world: 2         # recordings per generated world: 2 gives 230 worlds of obstacle looks (12 gave 39)
workers: 0                # simulator processes; 0 = one per core
mixed:                    # more families for the training pool (and val's new worlds): the training world's
                          # settings with these changed; add one with +acquire.mixed.sparse={bags:150}
  assorted:               # shape randomization: irregular prisms and clusters (conf/world/assorted.yaml)
    bags: 200
    obstacle_count: [10, 14]
heldout:                  # a second family recorded alongside, the test split; its worlds take
  family: unknown         # the training world's settings, only the family (shapes, looks) changes
  bags: 60
validation_family:        # a third, the `val` split only (never train or test): new obstacle kinds to
  family: novel           # choose on; like heldout, the training world's settings with this family
  bags: 40                # 0: none
recording_distance: 3.0   # D, metres from P_s to P_g
safe_d: 0.45              # metres kept between P_g and the obstacle
margin: 0.3               # r in D_s = D_r + r
empty_every: 5            # n: every n recordings, one empty run (state 6)
turn_deg: [60.0, 150.0]   # state 5 turn-away angle, drawn uniformly, side at random
speed: 0.5                # m/s while recording
timeout_s: 40.0           # per-state timeout, simulated seconds
turn_speed: 1.0           # rad/s while searching (states 0, 6) and turning (3, 5)
goal_tolerance: 0.02      # m: P_s reached (state 2)
heading_tolerance: 0.01   # rad: facing the run, turn done (states 3, 5)
goal_slack: 0.2           # m: state 3 drops a goal whose re-measured P_g is further than this from D
stop_distance: 0.05       # m: state 4 aborts if anything comes this close to the front (< safe_d - radius)
patrol:                   # waypoint loops (the `loop` group, other seeds than drive's), driven on the laser
  loops: 80               # per family below; 0: no patrols (40 and 160 measured: 80)
  families: [sparse, dense]
  driver:
    memory:
      threshold: 0.45     # pinned: the laser grid is 0 or 1, so any threshold drives alike; tuning the
                          # camera's (controller.memory.threshold) re-records nothing
      clearance: 0.35     # m, drive's 0.55 less: loops pass obstacles closer, for near views at the side
      camera_margin: 0.1  # pinned: unused on laser grids; changing the camera's re-records nothing
      camera_berth: 0.2   # pinned, as camera_margin
      skip_blocked_row: true  # the laser driver closes more loops with it (controller.memory says why)
  disturbance:            # DART: random yaw-rate offsets push the driver off its path; it recovers
    rate: 0.0             # rad/s, the largest offset (0: the driver alone)
    hold_s: 1.0           # s each offset is held
