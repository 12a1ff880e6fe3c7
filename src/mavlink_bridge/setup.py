from setuptools import find_packages, setup

package_name = "mavlink_bridge"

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
    description="MAVLink 2 bridge (cmd_accel -> SET_ATTITUDE_TARGET) and a point-mass fixed-wing MAVLink vehicle.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "bridge = mavlink_bridge.node:main",
            "bridge_host = mavlink_bridge.host:main",
            "vehicle = mavlink_bridge.vehicle:main",
            "fleet = mavlink_bridge.fleet:main",
        ]
    },
)
