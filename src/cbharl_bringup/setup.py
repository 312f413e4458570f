from setuptools import find_packages, setup

package_name = "cbharl_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="cbharl maintainers",
    maintainer_email="maintainers@cbharl.dev",
    description="The bringup of the cbharl graph: cbharl-launch, which starts the simulator, the retrieval service and the learners (or every node in one container), supervises and respawns them, watches the graph, and writes the run's results.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "cbharl-launch = cbharl_bringup.ros.launch:main",
        ],
    },
)
