from setuptools import find_packages, setup

package_name = "lat_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"lat_sim": ["examples/*.yaml", "planners/shipped/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lat-tuning maintainers",
    maintainer_email="maintainers@lat-tuning.dev",
    description=(
        "Closed-loop simulation, data preparation and offline evaluators of the lateral planner."
    ),
    license="MIT",
    entry_points={
        "console_scripts": [
            "lat_sim = lat_sim.cli.entry_points:lat_sim",
            "evaluate = lat_sim.cli.entry_points:evaluate",
            "make_bag = lat_sim.cli.entry_points:make_bag",
            "make_dataset = lat_sim.cli.entry_points:make_dataset",
            "play = lat_sim.cli.entry_points:play",
            "prepare = lat_sim.cli.entry_points:prepare",
            "replay = lat_sim.cli.entry_points:replay",
            "sim = lat_sim.cli.entry_points:sim",
            "synthesize = lat_sim.cli.entry_points:synthesize",
        ],
    },
)
