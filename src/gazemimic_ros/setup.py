"""ament_python build of the gazemimic_ros package (colcon): the executable, the launch file and the
parameters file. The node's code is the `gazemimic` package, installed beside it."""

from pathlib import Path

from setuptools import setup

PACKAGE = "gazemimic_ros"
HERE = Path(__file__).resolve().parent

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", [str(p.relative_to(HERE)) for p in sorted((HERE / "launch").glob("*.py"))]),
        (f"share/{PACKAGE}/config", [str(p.relative_to(HERE)) for p in sorted((HERE / "config").glob("*.yaml"))]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    entry_points={"console_scripts": [f"gazemimic_node = {PACKAGE}.main:main"]},
)
