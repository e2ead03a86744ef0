"""ament_python package plant_sim: the aircraft and powertrain simulated as a ROS 2 node."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "plant_sim"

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
    description="Plant simulation of a hybrid-electric aircraft (ROS 2 adapter over hybrid_em).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"plant_sim = {PACKAGE}.node:main",
        ],
    },
)
