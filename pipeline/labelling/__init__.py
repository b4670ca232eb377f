"""The label grid and the labels laser and odometry give it: beams, distances, time tables and the laser
oracle."""
