"""setuptools shim so colcon (ament_python) can build vivride_ros; pyproject.toml holds the metadata."""

from glob import glob

from setuptools import setup

PACKAGE = "vivride_ros"

setup(
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml") + glob("config/*.npz"))),
        (f"share/{PACKAGE}/config/scenarios", sorted(glob("config/scenarios/*.yaml"))),
        (f"share/{PACKAGE}/bags", sorted(glob("bags/*.mcap") + glob("bags/*.json"))),
    ],
)
