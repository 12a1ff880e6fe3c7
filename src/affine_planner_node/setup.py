from setuptools import find_packages, setup

package_name = "affine_planner_node"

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
    description="Affine planner: stress matrix, Lemmas 1-3, A(t), b(t) to the leaders (eq. 22).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": ["affine_planner = affine_planner_node.node:main"]},
)
