"""The thin ROS 2 layer: environment set-up, message conversion, QoS, the node, diagnostics.

Import :func:`vivride_ros.ros.env.ensure_ros_environment` (done by every entry point) before
rclpy or the generated messages.
"""
