import glob

from setuptools import find_packages, setup

package_name = "cbharl_agents"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", sorted(glob.glob("config/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="cbharl maintainers",
    maintainer_email="maintainers@cbharl.dev",
    description="Learning agents of the CB-HAQL reproduction (Q-learning, HAQL, CB-HAQL; pure core) and their ROS 2 nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "learner = cbharl_agents.ros.learner_node:main",
            "cbharl-experiment = cbharl_agents.experiment_cli:main",
            "cbharl-sweep = cbharl_agents.sweep:main",
        ],
    },
)
