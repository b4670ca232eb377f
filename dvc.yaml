# The pipeline. Each stage lists its own module (and the shared ones it imports) in deps and
# only the parameter groups it reads in params, so a change re-runs exactly what it touches.
stages:
  acquire:
    cmd: python -m pipeline.acquire
    deps:
      - pipeline/acquire.py
      - pipeline/bagio.py
      - sim
    params:
      - seed
      - world
      - robot
      - acquire
    outs:
      - data/bags:
          persist: true   # bags recorded with the same parameters are reused (thesis 4.4.5)
      - reports/acquire
  extract:
    cmd: python -m pipeline.extract
    deps:
      - data/bags
      - pipeline/extract.py
      - pipeline/labels.py
      - pipeline/bagio.py
      - pipeline/images.py
      - pipeline/dataset.py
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
      - data/dataset.h5
      - pipeline/train.py
      - pipeline/models.py
      - pipeline/model_io.py
      - pipeline/losses.py
      - pipeline/augment.py
      - pipeline/dataset.py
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
      - data/dataset.h5
      - data/model
      - pipeline/evaluate.py
      - pipeline/model_io.py
      - pipeline/dataset.py
    params:
      - seed
      - evaluate
    outs:
      - reports/evaluate
  drive:
    cmd: python -m pipeline.drive
    deps:
      - data/model
      - data/bags
      - pipeline/drive.py
      - sim
    params:
      - seed
      - robot
      - extract
      - controller
      - drive
    outs:
      - reports/drive
  report:
    cmd: python -m pipeline.report
    deps:
      - reports/acquire
      - reports/extract
      - reports/train
      - reports/evaluate
      - reports/drive
      - pipeline/report.py
    params:
      - report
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

plots:
  - reports/train/loss.csv:
      x: epoch
      y: [train_loss, val_loss]
      title: Training vs validation loss
  - reports/evaluate/roc.csv:
      x: fpr
      y: tpr
      title: ROC curves of selected cells
  - reports/evaluate/auc_heatmap.png
  - reports/extract/preview.png
