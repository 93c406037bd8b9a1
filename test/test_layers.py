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
