from setuptools import find_packages, setup

package_name = "sim_plants"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # Plant parameter files (one per plant) live next to the model code.
    package_data={"": ["*.yaml", "*.json", "*.csv"]},
    include_package_data=True,
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},  # colcon test runs test/ with pytest
    zip_safe=False,
    maintainer="ilc-ros maintainers",
    maintainer_email="maintainers@ilc-ros.org",
    description="Simulated plants of ilc-ros and their rclpy plant nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "printhead = sim_plants.nodes.plant_node:printhead_main",
            "ejet = sim_plants.nodes.plant_node:ejet_main",
            "murd = sim_plants.nodes.plant_node:murd_main",
            "inkjet_channel = sim_plants.nodes.plant_node:inkjet_channel_main",
            "plant = sim_plants.nodes.plant_node:main",
        ],
    },
)
