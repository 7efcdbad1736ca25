from setuptools import find_packages, setup

package_name = "lat_planner"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"lat_planner": ["ros/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", ["config/planner.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lat-tuning maintainers",
    maintainer_email="maintainers@lat-tuning.dev",
    description="Lateral MPC trajectory planner for lane keeping: QP core and ROS 2 node.",
    license="MIT",
    entry_points={
        "console_scripts": [
            "planner = lat_planner.ros.entry_points:planner",
        ],
    },
)
