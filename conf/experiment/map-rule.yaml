# @package _global_
# The occupancy map's blocked-row rule on (issue 15): the oracle closes more loops, the camera fewer
# (docs/experiments.md "Held-out worlds, loop sets and small obstacles").
controller:
  memory:
    skip_blocked_row: true
