"""ament_python build of edf_ros (the repository root is the ROS package)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "edf_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={f"{PACKAGE}.model": ["*.cpp"]},  # the C++ kernels, compiled on first use
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        *[(f"share/{PACKAGE}/{d}", glob(f"{d}/*.*")) for d in sorted(glob("models/*"))],
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="edf_ros developers",
    maintainer_email="edf-ros@example.org",
    description="Equivariant Descriptor Fields for few-shot pick-and-place, with ROS 2 nodes.",
    license="MIT",
    python_requires=">=3.11",
    entry_points={
        # Nodes are added here (and so under lib/edf_ros for `ros2 run`) as they land.
        "console_scripts": [
            "edf = edf_ros.cli:main",
            "perception_node = edf_ros.ros.perception_node:main",
            "infer_node = edf_ros.ros.infer_node:main",
            "mock_robot_node = edf_ros.ros.mock_robot_node:main",
            "record_node = edf_ros.ros.record_node:main",
        ],
    },
)
