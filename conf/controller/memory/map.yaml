# Occupancy map in the odometry frame (sim/control/occupancy.py): what the grids showed stays on the way once it
# left the 58 deg view, and what the camera later sees free is cleared.
enabled: true
threshold: 0.35           # a row above it places the obstacle at its tip (0.30, 0.35, 0.45 on 120 validation loops
                          # of the issue-15 model: 0.35, docs/experiments.md "Controller threshold")
free_level: 0.2           # a tip before the rising row, below it, is seen free
rows: [0, 10]             # rows used: farther ones see the walls
cell: 0.1                 # m
extent: 24.0              # m, side of the square map around where the drive starts
hit: 1.0                  # log-odds per sighting: one sighting marks a cell occupied
miss: 0.4                 # log-odds per free view
occupied: 0.5             # log-odds above which a cell blocks
bounds: [-2.0, 3.0]       # log-odds clamp: a false alarm clears in a few free views
clearance: 0.55           # m either side of a path: robot radius 0.27 plus the laser grid's tips' error
camera_margin: 0.1        # m of clearance added when camera grids fill the map (the drive's camera arm):
                          # its tips are less exact (chosen on validation loops: docs/experiments.md
                          # "Controller clearance")
berth: 0.0                # m more clearance kept where the detour allows (v3: controller.berth_detour_deg);
                          # none on the laser's exact map: it cost the oracle 11 of 120 validation loops
camera_berth: 0.2         # m of berth added for camera grids: a distance step of the grid (docs/experiments.md
                          # "A wider berth where it is free")
horizon: 1.5              # m of path checked; a detour's intermediary goal lies this far
skip_blocked_row: false   # true: a row where every range rises at once after an earlier row rose (the way
                          # blocked, as the oracle marks it) places nothing. It lifts the oracle (dense 98 ->
                          # 100 of 100 validation loops) but costs the camera 8 of 120 (docs/experiments.md)
