from setuptools import find_packages, setup

package_name = "maglev_numeric"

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
    description="The numeric path of maglev runs: the graph's control loop with the controllers in process, no DDS.",
    license="Apache-2.0",
)
