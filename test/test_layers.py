"""The core never imports the ROS wing: with rclpy, msg_adapters and the bag libraries made unimportable,
the simulator, training, evaluation, sweeps and the CLI still import (and a decision runs)."""
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

PROBE = r"""
import importlib.abc, sys

class Refuse(importlib.abc.MetaPathFinder):
    BLOCKED = ("rclpy", "msg_adapters", "rosbags", "mcap", "mcap_ros2", "nav_msgs", "geometry_msgs",
               "sensor_msgs", "visualization_msgs", "diagnostic_msgs", "rosgraph_msgs", "sg_dqn_nav.ros")
    def find_spec(self, name, path=None, target=None):
        if any(name == b or name.startswith(b + ".") for b in self.BLOCKED):
            raise ImportError(f"the core imported {name}")
        return None

sys.meta_path.insert(0, Refuse())
import numpy as np
import crowd_sim_node, crowd_sim_node.crowd_file, crowd_sim_node.orca_cases, crowd_sim_node.reference_data
import sg_dqn_nav, sg_dqn_nav.cli, sg_dqn_nav.evaluate, sg_dqn_nav.gym, sg_dqn_nav.methods
import sg_dqn_nav.training.selection, sg_dqn_nav.training.sweep, sg_dqn_nav.training.train
import sg_dqn_nav.tools.render, sg_dqn_nav.tools.figures, sg_dqn_nav.tools.curves
from crowd_sim_node import CrowdSim, SimConfig
from sg_dqn_nav.common.registry import METHODS
from sg_dqn_nav.methods import make_policy, method_module
for name in METHODS:
    method_module(name)
cfg = SimConfig.for_scenario("simple")
sim = CrowdSim(cfg)
obs = sim.reset("test", 0)
print("ok", make_policy("sg_dqn", cfg).predict(obs.robot, obs.humans).shape)
"""


def test_the_core_imports_and_decides_without_ros():
    proc = subprocess.run([sys.executable, "-c", PROBE], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "ok (2,)"


def test_the_probe_would_notice_a_ros_import():
    proc = subprocess.run([sys.executable, "-c", PROBE.replace("import numpy as np", "import sg_dqn_nav.ros.bags")],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "the core imported sg_dqn_nav.ros" in proc.stderr


# ---------------------------------------------------------------------------------------------------------------
# The same rule read from the source: every module of the core (crowd_sim_node/, sg_dqn_nav/ outside ros/ and
# the CLI above it), every import statement at any depth, lazy ones included, and every module name given to
# importlib as a string.
WING = ("rclpy", "msg_adapters", "rosbags", "mcap", "mcap_ros2", "sg_dqn_nav.ros")
ABOVE_THE_WING = {"sg_dqn_nav/cli.py"}


def _core_modules() -> list[Path]:
    learned = [f for f in sorted((REPO / "sg_dqn_nav").rglob("*.py"))
               if f.relative_to(REPO / "sg_dqn_nav").parts[0] != "ros"
               and f.relative_to(REPO).as_posix() not in ABOVE_THE_WING]
    return sorted((REPO / "crowd_sim_node").rglob("*.py")) + learned


def _imported_names(path: Path) -> list[tuple[int, str, list[str]]]:
    """Every import statement of ``path`` at any depth, with relative imports resolved: (line, the module named by
    the statement, the ``module.name`` of each name a ``from`` statement takes)."""
    import ast

    package = ".".join(path.relative_to(REPO).with_suffix("").parts[:-1])
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name, []) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the module's package
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parent + ([node.module] if node.module else []))
            found.append((node.lineno, base, [f"{base}.{alias.name}" for alias in node.names]))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.startswith("sg_dqn_nav.ros"):
            found.append((node.lineno, node.value, []))  # a module name for importlib
    return found


def _wing_imports(path: Path) -> list[str]:
    return [f"line {line}: {name}" for line, module, names in _imported_names(path) for name in [module] + names
            if any(name == w or name.startswith(w + ".") for w in WING)]


def test_no_core_module_imports_the_ros_wing_anywhere_in_its_source():
    modules = _core_modules()
    assert len(modules) > 20 and REPO / "sg_dqn_nav" / "schema.py" in modules
    offenders = {m.relative_to(REPO).as_posix(): hits for m in modules if (hits := _wing_imports(m))}
    assert offenders == {}


def test_the_source_check_sees_lazy_relative_and_importlib_imports():
    fake = REPO / "sg_dqn_nav" / "_probe_for_the_layer_test.py"
    source = ("def f():\n    from .ros import bags\n    from . import ros\n"
              "    import importlib\n    importlib.import_module('sg_dqn_nav.ros.sim_node')\n")
    fake.write_text(source)
    try:
        hits = _wing_imports(fake)
    finally:
        fake.unlink()
    assert [h.split(": ")[1] for h in hits] == ["sg_dqn_nav.ros", "sg_dqn_nav.ros.bags", "sg_dqn_nav.ros",
                                                 "sg_dqn_nav.ros.sim_node"]


# ---------------------------------------------------------------------------------------------------------------
# The floors, read from the source: each package of the repository sits on a floor and imports only from its own
# floor or below (every import statement, lazy ones included); no two modules import each other, directly or
# round a longer circle.
FLOORS = (
    ("crowd_sim_node", 0), ("sg_dqn_nav/__init__.py", 0),
    ("sg_dqn_nav/common", 1),
    ("sg_dqn_nav/methods", 2),
    ("sg_dqn_nav/evaluate.py", 3), ("sg_dqn_nav/gym.py", 3), ("sg_dqn_nav/paper.py", 3), ("sg_dqn_nav/schema.py", 3),
    ("sg_dqn_nav/tracking.py", 3),
    ("sg_dqn_nav/tools", 3),
    ("sg_dqn_nav/training", 4),
    ("msg_adapters", 5), ("sg_dqn_nav/ros", 5),
    ("sg_dqn_nav/cli.py", 6),
)


def _floor(relative: str) -> int:
    return next(floor for prefix, floor in FLOORS if relative == prefix or relative.startswith(prefix + "/"))


def _module_file(name: str) -> Path | None:
    """The repository file of a dotted module name (a package's __init__.py), or None outside the repository."""
    base = REPO.joinpath(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.exists():
            return candidate
    return None


def _imports(path: Path) -> set[Path]:
    """Every repository module ``path`` imports, at any depth of its source (``from pkg import name``: the submodule
    pkg.name if there is one, else pkg itself)."""
    found = set()
    for _, module, names in _imported_names(path):
        targets = [name if _module_file(name) else module for name in names] or [module]
        found |= {f for name in targets if (f := _module_file(name)) is not None and f != path}
    return found


def _repository_modules() -> list[Path]:
    return sorted(p for top in ("crowd_sim_node", "sg_dqn_nav", "msg_adapters") for p in (REPO / top).rglob("*.py"))


def test_every_module_imports_only_from_its_floor_or_below():
    modules = _repository_modules()
    assert len(modules) > 50
    upward = []
    for module in modules:
        rel = module.relative_to(REPO).as_posix()
        for target in _imports(module):
            trel = target.relative_to(REPO).as_posix()
            if _floor(trel) > _floor(rel):
                upward.append(f"{rel} (floor {_floor(rel)}) imports {trel} (floor {_floor(trel)})")
    assert upward == []


def test_no_circle_of_imports():
    graph = {m: _imports(m) for m in _repository_modules()}
    state: dict[Path, int] = {}  # 1 = on the current path, 2 = done
    circles = []

    def visit(node: Path, path: list[Path]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, set())):
            if state.get(nxt) == 1:
                circles.append(" -> ".join(p.relative_to(REPO).as_posix() for p in path[path.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for module in graph:
        if module not in state:
            visit(module, [module])
    assert circles == []


def test_the_floor_check_sees_an_upward_import():
    fake = REPO / "sg_dqn_nav" / "common" / "_probe_for_the_floor_test.py"
    fake.write_text("def f():\n    from ..methods import make_policy\n    from ..training import train\n")
    try:
        targets = sorted(t.relative_to(REPO).as_posix() for t in _imports(fake))
    finally:
        fake.unlink()
    assert targets == ["sg_dqn_nav/methods/__init__.py", "sg_dqn_nav/training/train.py"]
    assert [_floor(t) for t in targets] == [2, 4] and _floor("sg_dqn_nav/common/x.py") == 1
