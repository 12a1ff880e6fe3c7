from setuptools import find_packages, setup

package_name = "formation_bringup"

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
    maintainer="Formation swarm maintainers",
    maintainer_email="maintainers@formation-swarm.org",
    description="The formation command: simulate, compare, tune, launch, introspect, record.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        # Installed into <prefix>/bin (no script_dir override in setup.cfg) so that
        # `formation` is on PATH after sourcing ros2_ws/activate.sh.
        "console_scripts": ["formation = formation_bringup.cli:main"],
    },
)
