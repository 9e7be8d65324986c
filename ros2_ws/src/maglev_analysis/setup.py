from setuptools import find_packages, setup

package_name = "maglev_analysis"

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
    maintainer="maglev-sim maintainers",
    maintainer_email="maglev-sim@example.org",
    description="Analysis of recorded maglev runs (rosbag2/MCAP): step metrics, PSD and ride comfort, H1, loop health (no rclpy); the Foxglove WebSocket bridge node (live graph and bag replay).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "foxglove_bridge_node = maglev_analysis.foxglove_bridge_node:main",
        ],
    },
)
