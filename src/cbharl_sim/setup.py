import glob

from setuptools import find_packages, setup

package_name = "cbharl_sim"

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
    description="Simulator of AIBO robot soccer trials (pure core) and its ROS 2 nodes: simulator, scripted attacker, inspection helper.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "simulator = cbharl_sim.ros.simulator_node:main",
            "scripted_attacker = cbharl_sim.ros.scripted_attacker_node:main",
            "recorder = cbharl_sim.ros.recorder_node:main",
            "foxglove_bridge = cbharl_sim.ros.foxglove_node:main",
            "cbharl-inspect = cbharl_sim.ros.inspect:main",
            "cbharl-picture = cbharl_sim.render:main",
        ],
    },
)
