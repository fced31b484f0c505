"""What the ROS 2 nodes share: the topic contract, message <-> numpy conversion, QoS profiles,
topic/node introspection (`tools`) and the process launcher (`launch`).

Import-light on purpose: nothing here imports rclpy at package import time; each submodule that
needs it imports it itself, so `import kuka_rl.ros.launch` works without touching DDS.
"""
