"""ROS 2 shell of snake_bag: thin rclpy nodes that translate topics and services to the core."""
