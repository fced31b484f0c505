"""kuka_rl: robot learning for Kuka grasping in PyBullet, with a ROS 2 node graph on top.

Core logic lives here with no ROS import; `kuka_rl.ros` holds what the nodes share.
"""

__version__ = "0.1.0"
