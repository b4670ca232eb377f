"""The labels laser and odometry give the label grid (`sim.grid`): beams, time tables and the laser
oracle."""
