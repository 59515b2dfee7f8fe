"""edf_ros: Equivariant Descriptor Fields for few-shot pick-and-place, with ROS 2 nodes.

The core library (``edf_ros.geometry`` and the layers above it) imports no
ROS; ``edf_ros.ros`` is the only subpackage that imports rclpy and messages.
"""

__version__ = "0.1.0"
