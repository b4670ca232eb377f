# Bug2 with the VisBug shortcut (LaValle 12.3), the model's grid as the visibility sensor.
name: visbug
rows: 8                   # nearest rows: a column mean above threshold = boundary ahead
threshold: 0.5
hug_rate: 0.5             # rad/s arc back towards the boundary while the way is free
m_line_tolerance: 0.2     # m: on Bug2's m-line, leave the boundary
# MoveTowardsGoal (eq. 11, eq. 12)
speed: 0.35
gain: 1.5
heading_gate_deg: 25.0
goal_tolerance: 0.3
