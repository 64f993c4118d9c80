"""The install serves ROS 2 users: the ament index lists snake_atomic and `ros2 run`'s executables exist."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

NODES = ["sim_node", "executor_node", "planner_node", "twin_node", "recorder_node", "replay_node"]
PREFIX = Path(sys.prefix)


def test_ament_index_lists_the_package():
    env = dict(os.environ, AMENT_PREFIX_PATH=str(PREFIX))
    code = ("from ament_index_python.packages import get_packages_with_prefixes, get_package_share_directory;"
            "print('snake_atomic' in get_packages_with_prefixes(), get_package_share_directory('snake_atomic'))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    found, share = out.stdout.split()
    assert found == "True"
    assert (Path(share) / "package.xml").exists() and (Path(share) / "config" / "robot.yaml").exists()
    assert (Path(share) / "config" / "schemas" / "robot.schema.json").exists()   # the config schemas are data too


@pytest.mark.parametrize("node", NODES)
def test_ros2_run_executables_exist(node):
    exe = PREFIX / "lib" / "snake_atomic" / node
    assert exe.is_file() and os.access(exe, os.X_OK), exe


def test_installed_package_finds_its_config_outside_the_source_tree(tmp_path):
    """From another folder the installed copy (not the checkout) must find config/ under share/."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([str(PREFIX / "bin" / "snake"), "actions", "--json"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert '"relax"' in out.stdout


def test_colcon_workspace_build(tmp_path, repo):
    """A colcon workspace with this package builds and installs the ament index entry and node executables."""
    colcon = PREFIX / "bin" / "colcon"
    assert colcon.exists(), "colcon is part of the test extra"
    src = tmp_path / "src" / "snake_atomic"
    files = subprocess.run(["git", "ls-files"], cwd=repo, capture_output=True, text=True, check=True).stdout.split()
    for name in files:
        target = src / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes((repo / name).read_bytes())
        target.chmod((repo / name).stat().st_mode)
    out = subprocess.run([str(colcon), "build", "--packages-select", "snake_atomic"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    install = tmp_path / "install" / "snake_atomic"
    assert (install / "share" / "ament_index" / "resource_index" / "packages" / "snake_atomic").exists()
    assert (install / "share" / "snake_atomic" / "config" / "atomic_actions.yaml").exists()
    for node in NODES:
        assert os.access(install / "lib" / "snake_atomic" / node, os.X_OK), node


def test_ros2_run_launcher_starts_the_node_itself():
    """`ros2 run snake_atomic sim_node` runs <prefix>/lib/snake_atomic/sim_node: it must reach the node's main."""
    out = subprocess.run([str(PREFIX / "lib" / "snake_atomic" / "sim_node"), "--help"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "usage: sim_node" in out.stdout and "--params FILE" in out.stdout and "--ros-args" in out.stdout


def test_every_node_entry_calls_its_modules_main_directly():
    """Each node's console script, its `ros2 run` launcher and `snake NODE` run the node module's own main
    (not the snake CLI's parser): the one table snake_cli.main.NODES, and setup.py's entry points agree."""
    from importlib.metadata import distribution

    from snake_cli.main import NODES
    scripts = {ep.name: ep.value for ep in distribution("snake_atomic").entry_points if ep.group == "console_scripts"}
    assert {name: scripts.get(name) for name in NODES} == {name: f"{module}:main" for name, module in NODES.items()}
    assert scripts["snake"] == "snake_cli.main:main" and set(scripts) == {"snake", *NODES}
    for name, module in NODES.items():
        assert f'exec "$py" -m {module} "$@"' in (PREFIX / "lib" / "snake_atomic" / name).read_text(), name
    out = subprocess.run([str(PREFIX / "bin" / "twin_node"), "--params", "/no/such/file.yaml"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and out.stderr.strip() == "twin_node: error: no such parameter file: /no/such/file.yaml", out.stderr


def test_every_python_package_of_the_source_tree_is_installed(repo):
    """A subpackage left out of setup.py would work from the checkout and fail for `ros2 run` users."""
    from setuptools import find_packages
    expected = set(find_packages(str(repo), include=["snake_*"]))
    code = ("import importlib.util, sys, json; names = json.loads(sys.argv[1]); "
            "print(json.dumps([n for n in names if importlib.util.find_spec(n) is None]))")
    import json
    out = subprocess.run([str(PREFIX / "bin" / "python"), "-c", code, json.dumps(sorted(expected))],
                         cwd="/", capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == [] and len(expected) >= 6
