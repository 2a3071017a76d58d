"""Install script of the micropos_live ament_python package (colcon build / ros2 run conventions)."""

from setuptools import find_packages, setup

package_name = "micropos_live"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="micropos maintainers",
    maintainer_email="maintainers@micropos.dev",
    description="The live view: the graph's topics served to Foxglove over its WebSocket protocol.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "live_node = micropos_live.live_node:main",
        ],
    },
)
