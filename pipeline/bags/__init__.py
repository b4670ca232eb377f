"""ROS bags: writing one MCAP bag per recording, reading ROS 1 and ROS 2 bags (the fast MCAP/CDR path
included) and camera messages."""
