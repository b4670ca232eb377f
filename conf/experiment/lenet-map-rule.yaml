# @package _global_
# Issue 15's LeNet row: the thesis' network on this issue's bags and training, the map's blocked-row
# rule on (docs/experiments.md "Held-out worlds, loop sets and small obstacles").
defaults:
  - override /model: lenet
controller:
  memory:
    skip_blocked_row: true
