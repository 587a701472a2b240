"""ament_python package vsm_bringup: launch files, demo, parameter files, URDF, composition."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "vsm_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/urdf", glob("urdf/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="VSM rig software team",
    maintainer_email="rig-software@example.com",
    description="VSM rig suite bring-up: launch files, gait demo, ROS parameter files, URDF.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "calibrate = vsm_bringup.calibrate.tool:main",
            "experiment = vsm_bringup.experiment.tool:main",
            "gait_demo = vsm_bringup.demo.gait_demo:main",
            "rig_with_driver = vsm_bringup.rig_with_driver:main",
        ],
    },
)
