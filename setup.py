"""Where the wheel's files come from (the rest of the metadata is in pyproject.toml).

The scenario files and engine templates stay at the repository root, where the source tree (and an
editable install) reads them; a wheel carries them as package data, installed as
``barleydem/data/scenarios`` and ``barleydem/data/templates``.  :mod:`barleydem.paths` finds either.
"""
from setuptools import find_packages, setup

#: package in the wheel -> folder in the repository
DATA = {"barleydem.data.scenarios": "scenarios", "barleydem.data.templates": "templates"}

setup(
    packages=[*find_packages(include=["barleydem*"]), *DATA],
    package_dir=DATA,
    package_data={"barleydem": ["data/*.csv"], "barleydem.data.scenarios": ["*.toml"],
                  "barleydem.data.templates": ["*.lammps", "*.liggghts"]},
)
