# @package _global_
# The camera resolution's cost and gain: frames rendered and stored at 160x128 instead of 80x64 (the same
# 58 deg field of view, so 4x the pixels). 4x the bytes per frame (61.5 kB, bench/train), so the dataset
# outgrows the 4096 MiB default limit of train.max_dataset_mib; training steps cost 4-5x
# (bench/train --image-size 80x64 --image-size 160x128 measures both side by side).
robot:
  camera:
    width: 160
    height: 128
extract:
  image_width: 160
  image_height: 128
train:
  max_dataset_mib: 8192
