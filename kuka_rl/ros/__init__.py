"""What the ROS 2 nodes share: the topic contract, message <-> numpy conversion, QoS profiles and params.

Import-light on purpose: nothing here imports rclpy at package import time; each submodule that
needs it imports it itself, so `import kuka_rl.ros.contract` works without touching DDS. The launcher
and the topic/node tools are in kuka_rl.devtools.
"""
