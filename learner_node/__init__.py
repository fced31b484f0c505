"""ROS 2 learner_node package."""
