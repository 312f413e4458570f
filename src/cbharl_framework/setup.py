from setuptools import find_packages, setup

package_name = "cbharl_framework"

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
    description="The cbharl project's framework: settings declared once with their ranges, atomic result files, bounded input readers, the numba compile cache, the ROS environment, and the ROS plumbing of every node (start-up, parameters, the container, writers, the graph's names and QoS).",
    license="Apache-2.0",
)
