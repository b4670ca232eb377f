# Root of the composition. `dvc exp run -S group=choice` and `-S key=value` override it;
# the committed params.yaml is exactly this composition (tests/test_config.py checks it).
defaults:
  - world: dense
  - robot: tiago
  - grid: default     # the label grid: extract, the patrols' driver, the drive's oracle
  - loop: default     # the waypoint loops: the drive stage, the acquire stage's patrols
  - acquire: default
  - extract: default
  - model: resnet     # chosen on the validation split and loops over lenet (docs/experiments.md)
  - train: default
  - evaluate: default
  - controller: v3
  - drive: default
  - report: default
  - executor: local   # where acquire and drive run their jobs: local processes, or ray
  - paths: default    # every file and folder the stages read and write
  - profile: default
  - _self_

seed: 7
