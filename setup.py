"""Package discovery for torchrc (everything else is in pyproject.toml).

Every folder under ``torchrc/`` is found automatically: a package (with an ``__init__.py``) or a
data folder such as ``torchrc/configs/search`` (a namespace package, so its files ship). The
top-level ``robots/`` and ``baselines/`` folders (the user's layout) install inside the torchrc
namespace as ``torchrc.robots`` and ``torchrc.baselines``; every folder below ``robots/`` (one per
robot: URDF, robot.yaml, meshes) is a data package, so its files ship in the wheel.
"""

from setuptools import find_namespace_packages, setup

NO_CACHE = ["*__pycache__*", "*.egg-info*"]

packages = find_namespace_packages(include=["torchrc", "torchrc.*"], exclude=NO_CACHE)
package_dir = {"torchrc": "torchrc"}
for folder in ("robots", "baselines"):
    package_dir[f"torchrc.{folder}"] = folder
    packages.append(f"torchrc.{folder}")
    packages += [f"torchrc.{folder}.{p}" for p in find_namespace_packages(folder, exclude=NO_CACHE)]

setup(packages=sorted(packages), package_dir=package_dir)
