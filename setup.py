from glob import glob

from setuptools import find_packages, setup

package_name = "sg_dqn_nav"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=["sg_dqn_nav", "sg_dqn_nav.*", "crowd_sim_node", "crowd_sim_node.*",
                                    "msg_adapters", "msg_adapters.*"]),
    package_data={"sg_dqn_nav": ["models/*.pt"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/models", glob("sg_dqn_nav/models/*.pt")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="sg_dqn_nav developers",
    maintainer_email="dev@sg-dqn-nav.local",
    description="Robot navigation in a crowd with SG-DQN, its simulator, training and ROS 2 nodes",
    license="MIT",
    entry_points={
        "console_scripts": [
            "sg-dqn-nav = sg_dqn_nav.cli:main",
            "crowd_sim = sg_dqn_nav.ros.sim_node:main",
            "planner = sg_dqn_nav.ros.planner_node:main",
            "recorder = sg_dqn_nav.ros.recorder_node:main",
            "player = sg_dqn_nav.ros.player_node:main",
            "sg-dqn-nav-demo = sg_dqn_nav.ros.bringup:main",
        ],
    },
)
