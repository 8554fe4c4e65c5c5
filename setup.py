"""Which files the package installs; the metadata is in pyproject.toml.

The code packages are found as usual. The shipped scenarios and models stay at the top of the
repository (where a user reads and edits them) and are installed as package data under
``moe_demo_data/`` (``detectors/shipped.py`` finds them in either place). Each of their folders
is declared as a data-only package so that every file is installed and setuptools knows why.
"""

from setuptools import find_namespace_packages, find_packages, setup

CODE = ["demo", "demo.*", "robots", "robots.*", "skills", "skills.*", "detectors", "detectors.*"]
DATA = {"moe_demo_data.scenarios": "scenarios", "moe_demo_data.models": "models"}


def data_packages() -> dict[str, str]:
    """Every folder of the shipped data as a package name -> its folder in the repository."""
    out = {}
    for package, folder in DATA.items():
        out[package] = folder
        for sub in find_namespace_packages(where=folder):
            out[f"{package}.{sub}"] = f"{folder}/{sub.replace('.', '/')}"
    return out


DATA_PACKAGES = data_packages()
# The robot's meshes and URDFs, inside the robots package: data folders declared the same way.
ASSETS = [
    "robots.assets",
    *(f"robots.assets.{p}" for p in find_namespace_packages("robots/assets")),
]

setup(
    packages=find_packages(include=CODE) + ASSETS + list(DATA_PACKAGES),
    package_dir=DATA_PACKAGES,
    package_data={p: ["*"] for p in (*ASSETS, *DATA_PACKAGES)},
)
