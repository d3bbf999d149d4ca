"""Packaging for the ROS 2 (ament_python) package rpr_singularity_control.

Works both with ``colcon build`` (scripts in lib/rpr_singularity_control, data
in share/rpr_singularity_control) and with ``pip install -e .`` (scripts in
the environment's bin/).
"""

from glob import glob

from setuptools import setup

package_name = "rpr_singularity_control"

setup(
    name=package_name,
    version="0.1.0",
    description=(
        "Switching inverse-dynamics controller that drives a 2-RPR planar "
        "parallel manipulator through a drive singularity (after Özdemir, 2008)."
    ),
    license="Apache-2.0",
    maintainer="rpr_singularity_control maintainers",
    maintainer_email="maintainers@example.org",
    python_requires=">=3.11",  # datetime.UTC; ruff.toml targets py311
    packages=["rpr_interfaces", "rpr_mechanism", "rpr_plant", "rpr_control", "rpr_analysis"],
    package_data={"rpr_analysis": ["data/*.yaml"]},
    include_package_data=False,
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        (
            "share/" + package_name + "/config",
            sorted(glob("config/*.yaml") + glob("config/*.xml") + glob("config/*.json")),
        ),
        ("share/" + package_name + "/config/studies", sorted(glob("config/studies/*.yaml"))),
        *(
            ("share/" + package_name + "/" + directory, sorted(glob(directory + "/robot.*")))
            for directory in sorted(glob("config/mechanisms/*"))
        ),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py"))),
    ],
    # Runtime dependencies are pinned in requirements.txt (ROS 2 from PyPI
    # wheels) or come from the ROS distribution (package.xml, colcon).
    install_requires=[],
    zip_safe=False,
    entry_points={
        "console_scripts": [
            "rpr-sim = rpr_analysis.sim:main",
            "rpr-plan = rpr_analysis.plan:main",
            "rpr-plant = rpr_plant.plant_node:main",
            "rpr-controller = rpr_control.controller_node:main",
            "rpr-record = rpr_analysis.record:main",
            "rpr-run = rpr_analysis.run:main",
            "rpr-report = rpr_analysis.report:main",
            "rpr-replay = rpr_analysis.replay:main",
            "rpr-study = rpr_analysis.study:main",
        ],
    },
)
