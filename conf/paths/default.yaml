# Every file and folder the stages read and write, in one place; stages read `paths.*`, no module names
# one. Relative paths are taken from the folder a stage runs in: the project root, where DVC runs them.
# dvc.yaml repeats them literally (DVC needs them there); tests/test_config.py checks the two agree.
bags: data/bags                 # acquire -> extract, drive (bag_predictions.mp4)
dataset: data/dataset.h5        # extract -> train, evaluate
model: data/model               # train -> evaluate, drive: model.pt (weights + metadata), model.ts (export)
params_check: reports/params/valid.json   # the params stage's marker, a dep of every stage
reports:                        # one folder per stage: metrics.json and the files beside it
  acquire: reports/acquire
  extract: reports/extract
  train: reports/train
  evaluate: reports/evaluate
  drive: reports/drive
report:                         # the report stage's documents; they link the stage folders above
  markdown: reports/report.md
  latex: reports/report.tex
  html: reports/report.html   # self-contained: figures inlined, videos played from the stage folders
  compare_markdown: reports/compare.md   # `python -m pipeline.report compare`
  compare_latex: reports/compare.tex
