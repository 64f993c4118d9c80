"""Test, benchmark and docs helpers of the checkout, never installed: the graph probe (probe), a Foxglove
WebSocket client (foxglove_client), the paper-literal reference simulation loop (reference_impl), and the
docs generator (`python -m tools.docs`, with readme_results for the goals tables of docs/results.md and docs/performance.md)."""
