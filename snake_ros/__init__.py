"""The ROS layer every node of snake_atomic shares: graph names and QoS (graph_names), message <-> numpy
conversions (messages), parameters from config/snake_params.yaml (parameters), start-up, spin and stop
(node_runner, shutdown). The functional core never imports it."""
