"""ament_python package hybrid_em_flight: the flight launcher (``make flight``) and its launch
file."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hybrid_em_flight"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hybrid-em maintainers",
    maintainer_email="hybrid-em@example.com",
    description="Closed-loop flight of the hybrid-em nodes as separate processes, recorded to a "
                "bag and summarised; fault injection; a launch file.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"flight = {PACKAGE}.flight:main",
            f"bag_repair = {PACKAGE}.bag_repair:main",
        ],
    },
)
