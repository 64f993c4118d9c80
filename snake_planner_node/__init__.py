"""The planner side of snake_atomic: search over simulator clones, rankers, learning, and the planner node."""
