# @package _global_
# Two stacked frames: the frame and the view 0.4 s earlier (drive: 2 control steps at 5 Hz), 6 channels,
# for motion cues (a flat floor pattern moves as the floor does while the robot drives).
model:
  input_frames: 2
  frame_gap_s: 0.4
