"""Functional core of snake_planner_node: pure Python (numpy, PyBullet, scikit-learn, mcap); never imports rclpy."""
