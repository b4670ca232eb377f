# Root of the composition. `dvc exp run -S group=choice` and `-S key=value` override it;
# the committed params.yaml is exactly this composition (tests/test_config.py checks it).
defaults:
  - world: dense
  - robot: tiago
  - acquire: default
  - extract: default
  - model: lenet
  - train: default
  - evaluate: default
  - controller: v3
  - drive: default
  - report: default
  - profile: default
  - _self_

seed: 7
