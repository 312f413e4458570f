import glob

from setuptools import find_packages, setup

package_name = "cbharl_cbr"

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
    description="Case base, case retrieval and adaptation of CB-HAQL (pure core) and the ROS 2 retrieval service.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "retrieval = cbharl_cbr.ros.retrieval_node:main",
        ],
    },
)
