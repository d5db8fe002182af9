"""ROS: the only layer that imports rclpy and the message packages."""
