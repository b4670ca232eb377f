# Labels from laser + odometry (thesis 4.2, eq. 8-9).
# The label grid itself is the `grid` group (conf/grid): the patrols and the drive stage see it too.
input_dir: ${paths.bags}  # the bags to label: the acquire stage's, or a folder of real-robot bags
# A range with no obstacle beam is 0 (free) only when at least this fraction of its beams read valid
# (REP 117: +inf or within [range_min, range_max]; NaN and readings outside are invalid), else unknown.
# 0.5: a free label claims the whole range clear, so most of it must have been seen; the majority
# tolerates a few dropouts (glass, dark surfaces) yet masks a dead laser or a range it mostly cannot see.
min_valid_beam_fraction: 0.5
tolerance:
  forward: 0.1            # |dx - d_k| <= forward
  lateral: 0.15           # |dy| <= lateral
  heading_deg: 10.0       # |dtheta| <= heading
sync_tolerance_s: 0.06    # camera <-> scan/odometry nearest-in-time match
image_width: 80
image_height: 64
val_fraction: 0.2         # of each trained family's worlds (real bags: recording sessions), drawn whole
preview_frames: 12
# Rows per HDF5 chunk of the dataset: the unit train streams when the dataset exceeds train.max_dataset_mib
# (256 frames of 80x64 are 3.9 MB, one read). Storage only: no frame, label or params_hash changes.
chunk_frames: 256
