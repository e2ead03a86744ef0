"""ament_python package hybrid_em_node: flight plan, energy manager and recorder nodes."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hybrid_em_node"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hybrid-em maintainers",
    maintainer_email="hybrid-em@example.com",
    description="Energy-management nodes of a hybrid-electric aircraft (ROS 2 adapters).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"flight_plan = {PACKAGE}.flight_plan:main",
            f"energy_manager = {PACKAGE}.energy_manager:main",
            f"recorder = {PACKAGE}.recorder:main",
        ],
    },
)
