"""Bag I/O of snake_atomic: rosbag2 (Jazzy) folders with MCAP storage, written, read, recovered and rendered
without ROS (the recorder and player nodes are thin rclpy shells around this package)."""
from __future__ import annotations


class BagError(ValueError):
    """A bag is missing, unreadable, damaged or not a ros2 bag; the message says which and what to do."""


__all__ = ["BagError"]
