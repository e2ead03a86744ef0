"""ament_python package hybrid_em_ros: what every hybrid-em node shares (a library, no nodes)."""

from setuptools import find_packages, setup

PACKAGE = "hybrid_em_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hybrid-em maintainers",
    maintainer_email="hybrid-em@example.com",
    description="Shared ROS 2 side of hybrid-em: QoS, message conversions, parameter tables, "
                "node start-up, crash-safe bags.",
    license="Apache-2.0",
)
