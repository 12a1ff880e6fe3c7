from setuptools import find_packages, setup

package_name = "agent_node"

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
    description="One UAV of the formation as an rclpy node.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": ["agent = agent_node.node:main", "agent_host = agent_node.host:main"]},
)
