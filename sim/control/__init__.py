"""Avoidance controllers and the occupancy map they steer on: pure decision logic, no simulator."""
