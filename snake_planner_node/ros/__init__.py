"""ROS 2 shell of snake_planner_node: thin rclpy nodes that translate topics and services to the core."""
