"""The architecture as the folders show it (docs/architecture.md), checked on the source.

Three layers: the functional core (`*/core/`, `snake_config` and `snake_msgs_json`: pure Python over numpy, PyBullet,
scikit-learn, mcap; never rclpy), the ROS shell (`snake_ros`, the layer the nodes share, and `*/ros/`: thin rclpy
nodes) and the CLI (`snake_cli`).
An import may go down a layer or stay in it, never up; no module imports itself back through others; a
function-level import is kept for an optional dependency only; every ROS package the code imports is a
declared dependency in package.xml; every public function and class says in one line what it is for.
"""
from __future__ import annotations

import ast
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("snake_config", "snake_ros", "snake_sim_node", "snake_planner_node", "snake_bag", "snake_msgs_json", "snake_cli")
CORE, ROS, CLI = 0, 1, 2
LAYER_NAMES = {CORE: "core", ROS: "ROS shell", CLI: "CLI"}
# Optional dependencies (extras of setup.py, or a codec imageio loads only for MP4): imported where used, so
# that the package runs without them and says which extra is missing. (websockets: the test extra's, for the
# Foxglove client the tests and benchmarks share, tools.foxglove_client.)
OPTIONAL = {"ray", "foxglove", "imageio_ffmpeg", "websockets"}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@lru_cache(maxsize=None)
def modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((REPO / pkg).rglob("*.py"))}


def layer(module: str) -> int | None:
    """The layer of one of our modules (None for a package's own __init__ above its rooms)."""
    parts = module.split(".")
    if parts[0] == "snake_cli":
        return CLI
    if parts[0] in ("snake_msgs_json", "snake_config") or "core" in parts[1:2]:
        return CORE
    if parts[0] == "snake_ros" or "ros" in parts[1:2]:
        return ROS
    return None


def imports_of(module: str) -> list[tuple[str, int, bool]]:
    """(imported module, line, inside a function) for every import statement of `module`, resolved to the
    longest name that is one of our modules (or the top-level name of a third-party one)."""
    tree = ast.parse(modules()[module].read_text())
    inside: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inside.update(id(sub) for sub in ast.walk(node) if isinstance(sub, (ast.Import, ast.ImportFrom)))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:   # relative: from the module's own package, `level - 1` packages up
                package = module.split(".") if modules()[module].name == "__init__.py" else module.split(".")[:-1]
                base = ".".join(package[: len(package) - node.level + 1] + ([base] if base else []))
            names = [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            ours = next((".".join(parts[:k]) for k in range(len(parts), 0, -1) if ".".join(parts[:k]) in modules()), None)
            found.append((ours or parts[0], node.lineno, id(node) in inside))
    return found


def test_every_module_is_in_a_layer() -> None:
    unplaced = [m for m in modules() if layer(m) is None and modules()[m].name != "__init__.py"]
    assert not unplaced, f"modules outside core/, ros/ and snake_cli: {unplaced}"


def test_core_modules_never_import_rclpy() -> None:
    """Every core module imported in one fresh interpreter: no rclpy, no ROS message package, nothing of a
    higher layer comes in."""
    core = sorted(m for m in modules() if layer(m) == CORE)
    code = ("import importlib, json, sys\n"
            f"for m in {core!r}:\n    importlib.import_module(m)\n"
            "print(json.dumps(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(core) > 30, core
    ros_like = [m for m in loaded if m.split(".")[0] in ("rclpy", "rcl_interfaces", "rosidl_runtime_py")
                or m.split(".")[0].endswith("_msgs") or m.split(".")[0] == "std_srvs"]
    higher = [m for m in loaded if m in modules() and layer(m) in (ROS, CLI)]
    assert not ros_like, f"importing the core loaded {ros_like[:10]}"
    assert not higher, f"importing the core loaded {higher}"


def test_no_import_goes_up_a_layer() -> None:
    wrong = [f"{m}:{line} ({LAYER_NAMES[layer(m)]}) imports {target} ({LAYER_NAMES[layer(target)]})"
             for m in modules() if layer(m) is not None
             for target, line, _ in imports_of(m)
             if target in modules() and layer(target) is not None and layer(target) > layer(m)]
    assert not wrong, "\n".join(wrong)


def test_no_import_cycles() -> None:
    """No module reaches itself through the modules it imports, function-level imports included (an
    import inside a function hides a cycle, it does not remove it). A package's __init__ re-exporting its
    own modules is not a cycle."""
    graph = {m: {t for t, _, _ in imports_of(m) if t in modules() and t != m and not m.startswith(t + ".")}
             for m in modules()}
    cycles, state = [], {}

    def visit(m: str, stack: list[str]) -> None:
        state[m] = "open"
        for t in sorted(graph[m]):
            if state.get(t) == "open":
                cycles.append(" -> ".join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t, stack + [t])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "\n".join(cycles)


def test_function_level_imports_only_for_optional_dependencies() -> None:
    wrong = [f"{m}:{line} imports {target} inside a function"
             for m in modules() for target, line, inside in imports_of(m)
             if inside and target.split(".")[0] not in OPTIONAL]
    assert not wrong, f"{len(wrong)} function-level imports:\n" + "\n".join(wrong)


def declared_dependencies() -> set[str]:
    root = ET.parse(REPO / "package.xml").getroot()
    return {e.text.strip() for e in root if e.tag.endswith("depend") and e.text}


def test_every_ros_package_imported_is_declared_in_package_xml() -> None:
    ros_packages = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_srvs"}
    used = {t.split(".")[0] for m in modules() for t, _, _ in imports_of(m)}
    needed = {p for p in used if p in ros_packages or p.endswith("_msgs")}
    missing = sorted(needed - declared_dependencies())
    assert not missing, f"imported but not declared in package.xml: {missing}"


@pytest.mark.parametrize("package", PACKAGES)
def test_public_functions_and_classes_have_a_docstring(package: str) -> None:
    missing = []
    for m, path in modules().items():
        if not m.startswith(package):
            continue
        tree = ast.parse(path.read_text())

        def visit(body: list[ast.stmt], prefix: str) -> None:
            for node in body:
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
                    if ast.get_docstring(node) is None:
                        missing.append(f"{m}:{node.lineno} {prefix}{node.name}")
                    if isinstance(node, ast.ClassDef):
                        visit(node.body, node.name + ".")
        visit(tree.body, "")
    assert not missing, f"{len(missing)} without a docstring:\n" + "\n".join(missing)


def test_cli_command_table_matches_what_each_module_registers() -> None:
    """snake_cli.main.COMMANDS (which module a command imports) names exactly the commands each module adds."""
    import argparse
    import importlib

    from snake_cli.main import COMMANDS

    for module in set(COMMANDS.values()):
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(module).register(sub)
        assert set(sub.choices) == {c for c, m in COMMANDS.items() if m == module}, module


def test_an_offline_command_does_not_import_ros() -> None:
    """`snake plan` / `snake actions` load their own module only: no rclpy, no message package."""
    code = ("import sys\nfrom snake_cli.main import build_parser\n"
            "for command in ('plan', 'actions', 'simulate', 'collect', 'render'):\n    build_parser(command)\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'std_msgs', 'sensor_msgs')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout


def _top_level_names(folder: Path) -> set[str]:
    """The module names a script of `folder` could import from it (its files and packages)."""
    return {p.stem for p in folder.glob("*.py")} | {p.name for p in folder.iterdir() if (p / "__init__.py").exists()}


def test_bench_and_tests_never_import_each_other() -> None:
    """DESIGN: bench and tests use the package, never each other (no import of the other's modules, no
    sys.path entry to the other's folder); what both need lives in the package."""
    wrong = []
    for here, other in (("bench", "tests"), ("tests", "bench")):
        theirs = _top_level_names(REPO / other) - {"__init__"}
        for path in sorted((REPO / here).glob("*.py")):
            source = path.read_text()
            for node in ast.walk(ast.parse(source)):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
                for name in names:
                    top = name.split(".")[0]
                    if top == other or (top in theirs and top not in _top_level_names(REPO / here)):
                        wrong.append(f"{here}/{path.name}:{node.lineno} imports {name} ({other}/)")
                if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div) and isinstance(node.right, ast.Constant) \
                        and node.right.value == other and "sys.path" in source:   # REPO / "tests" on sys.path
                    wrong.append(f"{here}/{path.name}:{node.lineno} puts {other}/ on sys.path")
    assert not wrong, "\n".join(wrong)
