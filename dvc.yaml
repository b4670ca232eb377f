# The pipeline. Each stage lists the modules that shape its outputs in deps (the CLI, config,
# error and progress plumbing is left out: it changes no output) and only the parameter groups
# it reads in params, so a change re-runs exactly the stages it touches.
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
      - pipeline/runtime/config.py
      - pipeline/runtime/config_schema.py
    outs:
      - reports/params/valid.json:
          persist: true   # a refused params.yaml leaves the marker (and so every stage) as it was
  acquire:
    cmd: python -m pipeline.acquire
    deps:
      - reports/params/valid.json
      - pipeline/acquire.py
      - pipeline/acquisition/patrol.py
      - pipeline/acquisition/recording.py
      - pipeline/labelling/oracle.py
      - pipeline/labelling/labels.py
      - pipeline/bags/bagio.py
      - pipeline/bags/cdr.py
      - pipeline/bags/mcapscan.py
      - pipeline/bags/images.py
      # the simulator side the recordings come from: the straight runs, and the patrols' loops and driver
      - sim/rollout/acquisition.py
      - sim/rollout/patrol.py
      - sim/rollout/episode.py
      - sim/rollout/scenarios.py
      - sim/control/controllers.py
      - sim/control/occupancy.py
      - sim/bullet.py
      - sim/geometry.py
      - sim/params.py
      - sim/robot.py
      - sim/sensors.py
      - sim/simulator.py
      - sim/textures.py
      - sim/types.py
      - sim/world.py
    params:
      - seed
      - world
      - robot
      - acquire
      # the label grid the patrols' laser driver sees
      - extract.distance
      - extract.positions
      - extract.spacing
      - extract.ranges
      - extract.span_deg
      - extract.threshold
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
      - pipeline/labelling/labels.py
      - pipeline/labelling/sync.py
      - pipeline/bags/bagio.py
      - pipeline/bags/cdr.py
      - pipeline/bags/mcapscan.py
      - pipeline/bags/images.py
      - pipeline/dataset/preview.py
      - pipeline/dataset/schema.py
    params:
      - seed
      - robot
      - extract
      - acquire.heldout
    outs:
      - data/dataset.h5
      - reports/extract
  train:
    cmd: python -m pipeline.train
    deps:
      - reports/params/valid.json
      - data/dataset.h5
      - pipeline/train.py
      - pipeline/learning/training.py
      - pipeline/learning/frames.py
      - pipeline/learning/models.py
      - pipeline/learning/model_io.py
      - pipeline/learning/losses.py
      - pipeline/learning/augment.py
      - pipeline/learning/lr_range.py
      - pipeline/evaluation/auc.py
      - pipeline/dataset/schema.py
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
      - pipeline/evaluation/figures.py
      - pipeline/evaluation/auc.py
      - pipeline/learning/model_io.py
      - pipeline/learning/models.py
      - pipeline/dataset/schema.py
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
      - pipeline/labelling/oracle.py
      - pipeline/driving/prototype.py
      - pipeline/driving/video.py
      - pipeline/labelling/labels.py
      - pipeline/learning/model_io.py
      - pipeline/bags/bagio.py
      - pipeline/bags/images.py
      - sim
    params:
      - seed
      - world
      - robot
      - extract
      - controller
      - drive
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
      - pipeline/reporting/sections.py
      - pipeline/reporting/inputs.py
      - pipeline/reporting/document.py
      - pipeline/reporting/markdown.py
      - pipeline/reporting/latex.py
      - pipeline/reporting/monitoring.py
    params:
      - params.yaml:   # the report prints every parameter
    outs:
      - reports/report.md:
          cache: false
      - reports/report.tex:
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
# reports/report.md, which links them all.
plots:
  - loss:
      x: epoch
      y:
        reports/train/loss.csv: [train_loss, val_loss]
      title: Training vs validation loss
  - roc:
      x: fpr
      y:
        reports/evaluate/roc.csv: [tpr_d0_r2, tpr_d4_r0, tpr_d8_r2, tpr_d12_r4]
      title: ROC curves of selected cells
