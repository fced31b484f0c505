"""ROS 2 sim_node package."""
