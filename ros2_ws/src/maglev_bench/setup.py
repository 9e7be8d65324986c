from setuptools import find_packages, setup

package_name = "maglev_bench"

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
    description="Benchmarks of the maglev loop (scripts/bench_loop.py): the naive baseline loop and the floor "
                "(a bare ping-pong), the project's graph and numeric loop measured beside them, the per-step "
                "micro costs, the table, the verdicts and the figure.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["baseline_loop = maglev_bench.baseline_loop:main",
                            "floor_loop = maglev_bench.floor_loop:main"],
    },
)
