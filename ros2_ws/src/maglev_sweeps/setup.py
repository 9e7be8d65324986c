from setuptools import find_packages, setup

package_name = "maglev_sweeps"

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
    description="Parameter sweeps of the numeric loop on dask.distributed: axes and points, the resumable "
                "store, execution, the table (Parquet/CSV), figures, the Markdown summary, the ROS 2 check.",
    license="Apache-2.0",
)
