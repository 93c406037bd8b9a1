"""The ROS parameter files under ``config/``, generated from the nodes' settings classes (the one schema,
``sg_dqn_nav.schema``): ``python -m sg_dqn_nav.ros.config_files --write config``."""
from __future__ import annotations

import importlib

from ..schema import render_yaml

#: The parameter files under config/: node name -> (module, settings class, header). Imported lazily: the ROS
#: nodes' settings live beside the nodes.
CONFIG_FILES = {
    "crowd_sim": ("sg_dqn_nav.ros.sim_node", "CrowdSimSettings"),
    "planner": ("sg_dqn_nav.ros.planner_node", "PlannerNodeSettings"),
    "recorder": ("sg_dqn_nav.ros.recorder_node", "RecorderSettings"),
    "player": ("sg_dqn_nav.ros.player_node", "PlayerSettings"),
}


def config_file_text(node: str) -> str:
    """The generated text of ``config/<node>.yaml``."""
    module_name, cls_name = CONFIG_FILES[node]
    module = importlib.import_module(module_name)
    return render_yaml(node, getattr(module, cls_name), module.CONFIG_HEADER)


def main(argv: list[str] | None = None) -> int:
    import argparse
    from pathlib import Path

    parser = argparse.ArgumentParser(description="write the ROS parameter files generated from the settings classes")
    parser.add_argument("--write", type=Path, metavar="DIR", required=True, help="folder (the repo's config/)")
    args = parser.parse_args(argv)
    args.write.mkdir(parents=True, exist_ok=True)
    for node in CONFIG_FILES:
        path = args.write / f"{node}.yaml"
        path.write_text(config_file_text(node))
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
