"""plant_sim: the hybrid-electric aircraft simulated as a ROS 2 node (see :mod:`.node`)."""
