dataset: data/dataset.h5
model_dir: data/model     # evaluates model.ts, the TorchScript export the drive stage runs
reports_dir: reports/evaluate
threads: 2
batch_size: 512
bootstrap: 200            # frame resamples for the 95 % intervals
roc_cells: [[0, 2], [4, 0], [8, 2], [12, 4]]   # [distance index, range index] on the val split
sample_frames: 8          # rows of predictions.png
