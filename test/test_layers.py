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
import sg_dqn_nav, sg_dqn_nav.cli, sg_dqn_nav.evaluate, sg_dqn_nav.learners, sg_dqn_nav.policies
import sg_dqn_nav.selection, sg_dqn_nav.sweep, sg_dqn_nav.train
from crowd_sim_node import CrowdSim, SimConfig
from sg_dqn_nav.policies import make_policy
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


def _wing_imports(path: Path) -> list[str]:
    import ast

    package = ".".join(path.relative_to(REPO).with_suffix("").parts[:-1])
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the module's package
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parent + ([node.module] if node.module else []))
            names = [base] + [f"{base}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.startswith("sg_dqn_nav.ros"):
            names = [node.value]  # a module name for importlib
        found += [f"line {node.lineno}: {name}" for name in names
                  if any(name == w or name.startswith(w + ".") for w in WING)]
    return found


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
