"""Install script of the micropos_bringup ament_python package (colcon build / ros2 run conventions)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "micropos_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="micropos maintainers",
    maintainer_email="maintainers@micropos.dev",
    description=(
        "The micropos graph: description, parameter files, launch file, runner, the jobs and the "
        "micropos CLI."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "micropos = micropos_bringup.cli.main:main",
        ],
    },
)
