"""Functional core of snake_sim_node: pure Python (numpy, PyBullet, scikit-learn, mcap); never imports rclpy."""
