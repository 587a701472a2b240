"""ament_python package vsm_control: model library, CANopen driver and controller nodes."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "vsm_control"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/eds", glob("config/eds/*.eds")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="VSM rig software team",
    maintainer_email="rig-software@example.com",
    description="VSM ankle rig: model library, CANopen driver and stiffness/position controller.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "controller = vsm_control.controller.node:main",
            "driver = vsm_control.driver.node:main",
            "vsm-model = vsm_control.model.cli:main",
        ],
    },
)
