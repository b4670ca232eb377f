# @package _global_
# The fast training of docs/performance.md: bf16 on this CPU's AMX, 20 epochs instead of the then 40. The default
# pipeline in 11.3 minutes instead of about 21, at the same AUC and test-loop success, but fewer
# small-obstacle loops closed (validation 0.18 against 0.34).
train:
  epochs: 20
  precision: auto
