"""Simulator side: PyBullet worlds, the robot and its sensors, acquisition and avoidance controllers.

Knows nothing of DVC or Hydra: everything takes plain arguments or dataclasses.
"""
