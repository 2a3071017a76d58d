"""Install script of the micropos_bag ament_python package (colcon build / ros2 run conventions)."""

from setuptools import find_packages, setup

package_name = "micropos_bag"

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
    description=(
        "rosbag2-compatible MCAP bags without rosbag2: writer, reader with repair, plots; the recorder node."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder_node = micropos_bag.recorder_node:main",
        ],
    },
)
