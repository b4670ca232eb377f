# @package _global_
# The loop plan of issue 15's measurements (docs/experiments.md): 100 test loops per family, a Wilson
# half-width of 0.045 near 0.95, every loop driven by the oracle too. About 2.5x the default drive's time.
drive:
  loops: {validation: 40, validation_small: 40, test: 100, small: 40, blind: 10}
  oracle_loops: {validation: 40, validation_small: 40, test: 100, small: 40}
