"""The package's configuration and its file writes: the config/ YAML files found in the checkout or the
install share, checked against their schemas (loader); the nodes' parameter defaults of
config/snake_params.yaml (node_params); atomic file writes (files). Plain Python over PyYAML and jsonschema:
every layer reads it, it reads none of ours but snake_msgs_json."""
