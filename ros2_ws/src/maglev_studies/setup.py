from setuptools import find_packages, setup

package_name = "maglev_studies"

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
    description="The study's recomputations run as parameter sweeps: Section 2.5's guideway figures "
                "(Figs. 3-17) and the design toolkit's gain sweeps in the time domain.",
    license="Apache-2.0",
)
