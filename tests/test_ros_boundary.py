"""README's rule: no module outside kuka_rl/ros/, kuka_rl/devtools/ and the three node packages imports ROS,
so training, evaluation and the experiment runner work where no ROS is installed. Checked by parsing every
module under kuka_rl/ (imports anywhere in a file, ``importlib.import_module("...")`` with a literal name too)."""

from __future__ import annotations

import ast
import importlib.metadata
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "kuka_rl"
ALLOWED = ("ros", "devtools")  # folders of kuka_rl/ that may import ROS
ROS_SUFFIXES = ("_msgs", "_srvs", "_interfaces")


def ros_modules() -> set[str]:
    """Top-level modules that ROS distributions install here (their wheels are named ros-*), and rclpy's family
    by name, so the check still means something where ROS is not installed."""
    installed = {module for module, dists in importlib.metadata.packages_distributions().items()
                 if any(d.lower().replace("_", "-").startswith("ros-") for d in dists)}
    return installed | {"rclpy", "rcl", "rmw", "rosidl_runtime_py", "ament_index_python", "launch", "launch_ros"}


def is_ros(module: str, ros: set[str]) -> bool:
    top = module.split(".")[0]
    return top in ros or top.endswith(ROS_SUFFIXES)


def imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None))
              in ("import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)):
            names.add(node.args[0].value)
    return names


def ros_imports(paths: list[Path]) -> dict[str, list[str]]:
    ros = ros_modules()
    found = {}
    for path in paths:
        hits = sorted(m for m in imported_modules(path) if is_ros(m, ros))
        if hits:
            found[str(path.relative_to(PACKAGE.parent))] = hits
    return found


def test_no_module_outside_ros_and_devtools_imports_ros():
    outside = [p for p in sorted(PACKAGE.rglob("*.py")) if p.relative_to(PACKAGE).parts[0] not in ALLOWED]
    assert len(outside) > 20  # the scan sees the package
    assert ros_imports(outside) == {}


def test_the_scan_finds_the_imports_it_is_meant_to_forbid():
    found = ros_imports(sorted((PACKAGE / "ros").rglob("*.py")) + sorted((PACKAGE / "devtools").rglob("*.py")))
    assert "rclpy" in found["kuka_rl/ros/node_main.py"]
    assert any(m.endswith("_msgs") or m.startswith("sensor_msgs") for hits in found.values() for m in hits)
    assert "kuka_rl/devtools/topic_tools.py" in found
