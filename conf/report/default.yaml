# The run report (reports/report.md, .tex, .html) and its monitoring checks (thesis 4.4).
title: Self-supervised camera obstacle avoidance
baseline: true                # the summary sets the baseline commit's figures (`dvc exp show`) beside the run's
checks:                       # a run past a threshold gets a warning with the number and what to try
  bottleneck_share: 0.5       # slowest stage's share of the summed stage wall time
  acquisition_efficiency: 0.7 # acquire frames_per_s / limit_frames_per_s below this
  unknown_fraction: 0.3       # fraction of unknown labels at any intermediary distance above this
  invalid_beam_fraction: 0.05 # a bag whose laser beams (within the span) are NaN or out of range above this
  positive_rate: [0.02, 0.5]  # a laser range whose positive rate lies outside [low, high]
  trend_epochs: 3             # the loss trends are judged over the last this many epochs
  overfit_rise: 0.05          # generalization error rise over them, as a fraction of the final val loss
  underfit_drop: 0.05         # val loss drop over them, as a fraction of its value at their start
