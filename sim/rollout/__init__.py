"""What runs in the simulator over time: the acquisition state machine, patrols, closed-loop episodes and
their waypoint loops."""
