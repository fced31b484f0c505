"""Development tools around the ROS graph, stand-ins for what ros2cli and launch would do here.

`launch`: the node graph (`kuka_rl launch`, `kuka_rl run`); `topic_tools`: `kuka_rl topic` / `kuka_rl node`.

Import-light on purpose: nothing here imports rclpy at package import time; the topic tools import it
where they talk to DDS, so `import kuka_rl.devtools.launch` works without touching DDS.
"""
