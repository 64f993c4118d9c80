"""snake_atomic: one ament_python package, installable by pip (PyPI wheels of ROS 2 Jazzy) and by colcon."""
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "snake_atomic"
# Each node's console script calls its module's main (snake_cli.main.NODES has the same table: tests/test_install.py).
NODES = {"sim_node": "snake_sim_node.ros.sim_node", "executor_node": "snake_sim_node.ros.executor_node",
         "planner_node": "snake_planner_node.ros.planner_node", "twin_node": "snake_sim_node.ros.twin_node",
         "recorder_node": "snake_bag.ros.recorder_node", "replay_node": "snake_bag.ros.replay_node",
         "foxglove_node": "snake_bag.ros.foxglove_node"}
HERE = Path(__file__).parent


def files(folder: str, pattern: str = "*") -> list[str]:
    return sorted(str(p) for p in Path(folder).glob(pattern) if p.is_file())


setup(
    name=PACKAGE,
    version="0.1.0",
    description="Snake robot locomotion by searched atomic actions with SVM-pruned beam search (ROS 2 Jazzy)",
    long_description=(HERE / "README.md").read_text() if (HERE / "README.md").exists() else "",
    long_description_content_type="text/markdown",
    license="Apache-2.0",
    python_requires=">=3.10",
    packages=find_packages(include=["snake_config*", "snake_ros*", "snake_sim_node*", "snake_planner_node*", "snake_msgs_json*", "snake_cli*", "snake_bag*"]),
    package_data={"snake_msgs_json": ["schemas/*.json"]},
    data_files=[
        # The ament index marker and package manifest: `ros2 run` and ament_index find the package.
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", files("config", "*.yaml")),
        ("share/" + PACKAGE + "/config/schemas", files("config/schemas", "*.json")),
        ("share/" + PACKAGE + "/models", files("models", "*.npz")),
        ("share/" + PACKAGE + "/launch", files("launch", "*.py")),
        # `ros2 run snake_atomic <node>` executes <prefix>/lib/snake_atomic/<node>; pip ignores setup.cfg's
        # install_scripts, so small launchers are installed there as data.
        ("lib/" + PACKAGE, [f"resource/lib/{node}" for node in NODES]),
    ],
    install_requires=[
        "ros-jazzy-rclpy>=7.1,<8",
        "ros-jazzy-rmw-fastrtps-cpp>=8.4,<9",
        "ros-jazzy-common-interfaces>=5.3,<6",
        "ros-jazzy-rosgraph-msgs>=2.0,<3",
        "pybullet>=3.2.5,<3.3",
        "numpy>=1.26,<3",
        "scikit-learn>=1.4,<2",
        "mcap>=1.2,<2",
        "mcap-ros2-support>=0.5,<1",      # the ros2 decoder, an independent reader of our bags
        "rosbags>=0.10,<0.12",            # rosbag2 folders with QoS metadata; an independent reader
        "zstandard>=0.22",                # zstd chunks
        "PyYAML>=6,<7",
        "jsonschema>=4.18,<5",            # JSON message payloads
        "tqdm>=4.66,<5",                  # progress bars on stderr
        "imageio>=2.31,<3",               # GIF rendering
        "matplotlib>=3.8,<4",             # stills and plots
    ],
    extras_require={
        "test": ["pytest>=8,<10", "pytest-timeout>=2.2,<3",
                 "colcon-common-extensions>=0.3,<1",    # the colcon workspace build is tested too
                 "websockets>=12,<18"],                 # a Foxglove WebSocket client in the foxglove_node tests
        "ray": ["ray[default]>=2.9,<3"],
        "foxglove": ["foxglove-sdk>=0.30,<0.31"],   # foxglove_node: the live view over the Foxglove WebSocket protocol
    },
    entry_points={
        "console_scripts": ["snake = snake_cli.main:main"]
        + [f"{node} = {module}:main" for node, module in NODES.items()],
    },
    zip_safe=False,
)
