from setuptools import find_packages, setup

package_name = "lat_tuner"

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
    maintainer="lat-tuning maintainers",
    maintainer_email="maintainers@lat-tuning.dev",
    description="Automatic tuning of the lateral planner cost weights from recorded drives.",
    license="MIT",
    entry_points={
        "console_scripts": [
            "tune = lat_tuner.cli.entry_points:tune",
            "experiment = lat_tuner.cli.entry_points:experiment",
            "neutral = lat_tuner.cli.entry_points:neutral",
            "bench = lat_tuner.cli.entry_points:bench",
        ],
    },
)
