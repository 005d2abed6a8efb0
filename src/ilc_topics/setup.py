from setuptools import find_packages, setup

package_name = "ilc_topics"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},  # colcon test runs test/ with pytest
    zip_safe=True,
    maintainer="ilc-ros maintainers",
    maintainer_email="maintainers@ilc-ros.org",
    description="Topic names, QoS profiles and message validation shared by ilc-ros nodes and device drivers.",
    license="Apache-2.0",
)
