"""Robot side of snake_atomic: the simulation core (robot model, terrain, atomic actions, reward, clone)
and the ROS 2 sim and executor nodes around it. The core modules never import rclpy."""
