"""Unit factors between the core's units (MJ, MW) and SI (J, W, what the ROS messages carry)."""

J_PER_MJ = 1e6
W_PER_MW = 1e6
