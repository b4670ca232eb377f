# @package _global_
# The loop plan for choosing a controller setting (docs/experiments.md "Controller threshold"): 40 validation
# and 40 small-obstacle validation loops per validation family, the camera alone, no test loops (they are
# never chosen on), no bags. `python -m pipeline.drive +experiment=validation-sweep controller.memory.
# threshold=0.35 paths.reports.drive=<scratch folder>` drives the current model: no retraining.
drive:
  loops: {validation: 40, validation_small: 40, test: 0, small: 0, blind: 0}
  oracle_loops: {validation: 0, validation_small: 0, test: 0, small: 0}
  arms: [camera]
  bags: none
