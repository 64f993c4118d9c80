"""Planning for the snake: search, learning (features, SVMs) and the planner node."""
