"""ROS 2 adapters: the only part of edf_ros that imports rclpy and message types."""
