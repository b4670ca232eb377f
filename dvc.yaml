# The pipeline. Each stage's deps cover every first-party module its `python -m` module imports,
# directly or not: tests/test_dvc_deps.py computes that set and fails on a module no dep covers, a
# dep that covers nothing, a parameter read but not in params, or another stage's output read but
# not a dep. A package a stage uses as a whole is a folder dep, so a module added to it is covered;
# a package it uses one module of (a simulator helper in extract, the dataset reader in train) is a
# file dep, so the other modules' changes re-run nothing. Left out, as plumbing that changes no
# output: runtime/cli.py (argv in, exit code and one error line out), runtime/errors.py (exception
# classes), runtime/progress.py (progress bars on stderr) and, for every stage but `params`,
# runtime/config_schema.py (it accepts or refuses params.yaml, which the params stage does before
# any other runs). Not plumbing, the other runtime modules: config.py (params_hash names every bag
# and the dataset), monitor.py (the metrics and manifest JSON), atomic.py and csvfile.py (the file
# writes) and pool.py (which jobs run, and the order their results come back in).
stages:
  # First of all: params.yaml validated as a whole (types from conf/, ranges in config_schema.py),
  # so that a bad `dvc exp run -S` value fails here, before DVC removes any stage's outputs. Its
  # output is the same for every valid params.yaml: depending on it re-runs no stage by itself.
  params:
    cmd: python -m pipeline.params check
    deps:
      - params.yaml
      - conf
      - pipeline/params.py
      - pipeline/runtime/atomic.py
      - pipeline/runtime/config.py
      - pipeline/runtime/config_schema.py
      - sim/typed.py   # the settings builder of pipeline/runtime/config.py
    outs:
      - reports/params/valid.json:
          persist: true   # a refused params.yaml leaves the marker (and so every stage) as it was
  acquire:
    cmd: python -m pipeline.acquire
    deps:
      - reports/params/valid.json
      - pipeline/acquire.py
      - pipeline/acquisition
      - pipeline/bags
      - pipeline/labelling   # the patrols' laser driver sees the label grid
      - pipeline/runtime/atomic.py
      - pipeline/runtime/config.py
      - pipeline/runtime/executor.py   # local processes or Ray tasks; the bags are the same
      - pipeline/runtime/monitor.py
      - pipeline/runtime/pool.py
      # the straight runs, and the patrols' loops and driver; bags persist, so a re-run re-records none
      # whose parameters are unchanged
      - sim
    params:
      - seed
      - world
      - robot
      - acquire
      - grid   # the label grid the patrols' laser driver sees
      - loop   # the patrols' waypoint loops
      - executor   # read to run the jobs; changes no bag (a changed one re-plans and reuses every bag)
    outs:
      - data/bags:
          persist: true   # bags recorded with the same parameters are reused (thesis 4.4.5)
      - reports/acquire
  extract:
    cmd: python -m pipeline.extract
    deps:
      - reports/params/valid.json
      - data/bags
      - pipeline/extract.py
      - pipeline/extraction
      - pipeline/bags
      - pipeline/dataset
      - pipeline/labelling
      - pipeline/runtime/atomic.py
      - pipeline/runtime/config.py
      - pipeline/runtime/csvfile.py
      - pipeline/runtime/monitor.py
      - sim/geometry.py
      - sim/grid.py
      - sim/types.py
      - sim/typed.py   # the settings builder of pipeline/runtime/config.py
    params:
      - seed
      - robot
      - grid
      - extract
      - acquire.heldout
      - acquire.validation_family   # its bags are all val
    outs:
      - data/dataset.h5
      - reports/extract
  train:
    cmd: python -m pipeline.train
    deps:
      - reports/params/valid.json
      - data/dataset.h5
      - pipeline/train.py
      - pipeline/learning
      - pipeline/dataset/schema.py
      - pipeline/evaluation/auc.py
      - pipeline/runtime/atomic.py
      - pipeline/runtime/config.py
      - pipeline/runtime/csvfile.py
      - pipeline/runtime/monitor.py
      - sim/grid.py   # the label grid
      - sim/typed.py   # the settings builder of pipeline/runtime/config.py
    params:
      - seed
      - model
      - train
    outs:
      - data/model
      - reports/train
  evaluate:
    cmd: python -m pipeline.evaluate
    deps:
      - reports/params/valid.json
      - data/dataset.h5
      - data/model
      - pipeline/evaluate.py
      - pipeline/evaluation
      - pipeline/learning/model_io.py
      - pipeline/learning/models.py
      - pipeline/dataset/schema.py
      - pipeline/runtime/atomic.py
      - pipeline/runtime/config.py
      - pipeline/runtime/csvfile.py
      - pipeline/runtime/monitor.py
      - sim/grid.py   # the label grid
      - sim/typed.py   # the settings builder of pipeline/runtime/config.py
    params:
      - seed
      - evaluate
    outs:
      - reports/evaluate
  drive:
    cmd: python -m pipeline.drive
    deps:
      - reports/params/valid.json
      - data/model
      - data/bags
      - pipeline/drive.py
      - pipeline/driving
      - pipeline/evaluation/intervals.py   # the success rates' Wilson intervals
      - pipeline/bags
      - pipeline/labelling   # the laser oracle the camera is scored against
      - pipeline/learning/model_io.py
      - pipeline/learning/models.py
      - pipeline/runtime/atomic.py
      - pipeline/runtime/config.py
      - pipeline/runtime/csvfile.py
      - pipeline/runtime/executor.py
      - pipeline/runtime/monitor.py
      - pipeline/runtime/pool.py
      - sim
    params:
      - seed
      - world
      - robot
      - grid
      - loop
      - controller
      - drive
      - executor   # read to run the episodes; changes no result
      - acquire.heldout.family   # never a validation family
    outs:
      - reports/drive
  report:
    cmd: python -m pipeline.report
    deps:
      - reports/params/valid.json
      - reports/acquire
      - reports/extract
      - reports/train
      - reports/evaluate
      - reports/drive
      - pipeline/report.py
      - pipeline/reporting
      - pipeline/evaluation/intervals.py   # the drive tables' Wilson intervals
      - pipeline/runtime/atomic.py
      - pipeline/runtime/config.py
      - sim/typed.py   # the settings builder of pipeline/runtime/config.py
    params:
      - params.yaml:   # the report prints every parameter
    outs:
      - reports/report.md:
          cache: false
      - reports/report.tex:
          cache: false
      - reports/report.html:
          cache: false

metrics:
  - reports/acquire/metrics.json
  - reports/extract/metrics.json
  - reports/train/metrics.json
  - reports/evaluate/metrics.json
  - reports/drive/metrics.json

# Named plots with their files under `y`: DVC resolves them without opening the output directories,
# whose listings a fresh clone's empty cache lacks (a plot named by its path inside reports/train
# made a single-stage `dvc exp run` there fail: "failed to load directory ('reports', 'train')").
# Image plots can only be named by their path, so the figures (preview, AUC heatmap) are left to
# reports/report.md, which links them all. `dvc plots show` draws these three for the workspace,
# `dvc plots diff <rev or experiment> ...` overlays them run against run (README, cookbook).
plots:
  - loss:
      template: linear
      x: epoch
      y:
        reports/train/loss.csv: [train_loss, val_loss]
      title: Training vs validation loss
      x_label: epoch
      y_label: loss (train.loss)
  - roc:
      template: simple
      x: fpr
      y:   # the columns of the default evaluate.roc_cells: other cells need their names here
        reports/evaluate/roc.csv: [tpr_d0_r2, tpr_d4_r0, tpr_d8_r2, tpr_d12_r4]
      title: ROC curves of selected cells (validation split)
      x_label: false positive rate
      y_label: true positive rate
  - auc_per_distance:
      template: linear
      x: distance_m
      y:
        reports/evaluate/auc_per_distance.csv: [auc_val, auc_test_unknown, auc_val_near_miss, auc_val_clear]
      title: AUC per intermediary distance (mean over the ranges; val against near-miss / other negatives)
      x_label: distance ahead (m)
      y_label: ROC AUC
