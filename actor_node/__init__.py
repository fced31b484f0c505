"""ROS 2 actor_node package."""
