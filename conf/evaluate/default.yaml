threads: 2
batch_size: 512
bootstrap: 200            # resamples of the worlds (all their frames at once) for the 95 % intervals
roc_cells: [[0, 2], [4, 0], [8, 2], [12, 4]]   # [distance index, range index] on the val split
sample_frames: 8          # rows of predictions.png
