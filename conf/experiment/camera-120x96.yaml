# @package _global_
# The camera between the default and camera-160x128: frames rendered and stored at 120x96 (the same 58 deg
# field of view, 2.25x the pixels; a 6 cm post keeps about 4 columns at 1.5 m instead of 3). The
# dataset (34.6 kB a frame) stays under train.max_dataset_mib; docs/experiments.md, "A camera of 120x96".
robot:
  camera:
    width: 120
    height: 96
extract:
  image_width: 120
  image_height: 96
