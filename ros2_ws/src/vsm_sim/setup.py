"""ament_python package vsm_sim: rig physics and simulated CANopen devices."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "vsm_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="VSM rig software team",
    maintainer_email="rig-software@example.com",
    description="Simulated VSM test rig: physics plus simulated CANopen devices.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "rig = vsm_sim.rig:main",
            "validate = vsm_sim.validation:main",
            "truth = vsm_sim.truth:main",
        ],
    },
)
