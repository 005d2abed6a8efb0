import glob

from setuptools import find_packages, setup

package_name = "ilc_nodes"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", sorted(glob.glob("launch/*.launch.py"))),
        ("share/" + package_name + "/config", sorted(glob.glob("config/*.yaml"))),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},  # colcon test runs test/ with pytest
    zip_safe=True,
    maintainer="ilc-ros maintainers",
    maintainer_email="maintainers@ilc-ros.org",
    description="ROS 2 nodes of ilc-ros and the ilc command line.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "learner = ilc_nodes.learner_node:main",
            "pulse_server = ilc_nodes.pulse_server_node:main",
            "trial_logger = ilc_nodes.trial_logger_node:main",
            "replay = ilc_nodes.replay_node:main",
            "learners = ilc_nodes.fleet:learners_main",
            "plants = ilc_nodes.fleet:plants_main",
            "foxglove_bridge = ilc_nodes.foxglove_bridge:main",
            "ilc = ilc_nodes.cli.main:main",
        ],
    },
)
