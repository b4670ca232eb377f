threads: 2
batch_size: 512
bootstrap: 200            # resamples of the worlds (all their frames at once) for the 95 % intervals
roc_cells: [[0, 2], [4, 0], [8, 2], [12, 4]]   # [distance index, range index] on the val split
sample_frames: 8          # rows of predictions.png
near_miss_rows: 2         # a known negative with a known positive up to 2 rows (0.4 m) beyond it in its range is a
                          # near miss (auc_per_distance.csv's *_near_miss and *_clear columns, docs/experiments.md)
