"""Maps the top-level folders onto the ``cbnirl`` namespace.

``models/``, ``inference/``, ``sim/`` and ``analysis/`` install as ``cbnirl.models`` etc.;
``cbnirl`` itself has no ``__init__.py`` (an implicit namespace), so nothing installs as a
top-level ``models``.
"""

from setuptools import find_packages, setup

LAYERS = ("models", "inference", "sim", "analysis")


def _packages() -> list[str]:
    found = []
    for layer in LAYERS:
        found.append(f"cbnirl.{layer}")
        found += [f"cbnirl.{layer}.{sub}" for sub in find_packages(where=layer)]
    return found


setup(packages=_packages(), package_dir={"cbnirl": "."})
