"""Package list only (metadata lives in pyproject.toml): the Python packages found below, plus the
top-level ``shaders/`` folder installed as the data package ``mocapsphere_shaders``."""

from setuptools import find_packages, setup

setup(packages=find_packages(include=["mocapsphere_core*", "app*"]) + ["mocapsphere_shaders"],
      package_dir={"mocapsphere_shaders": "shaders"})
