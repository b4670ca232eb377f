bootstrap: 200
roc_cells: [[0, 2], [4, 0], [8, 2], [12, 4]]
sample_frames: 8
