from setuptools import find_packages, setup

package_name = "maglev_bringup"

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
    description="Orchestration of maglev runs: run configuration, the node graph (processes or one process), the numeric loop without DDS and replay.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["graph_host = maglev_bringup.graph_host:main"],
    },
)
