"""Functional core of snake_bag: pure Python (numpy, PyBullet, scikit-learn, mcap); never imports rclpy."""
