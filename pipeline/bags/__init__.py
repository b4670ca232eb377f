"""ROS bags: names and identity (`names`), writing one MCAP bag per recording (`writer`), reading ROS 1
and ROS 2 bags (`reader`, with the fast MCAP/CDR path in `mcapscan` and `cdr`) and camera messages."""
