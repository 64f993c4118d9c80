"""The `snake` command: every node and offline tool of snake_atomic behind one entry point."""
