"""Maps the top-level folders onto the ``cbnirl`` namespace.

``models/``, ``inference/``, ``sim/`` and ``analysis/`` install as ``cbnirl.models`` etc.;
``cbnirl`` itself has no ``__init__.py`` (an implicit namespace), so nothing installs as a
top-level ``models``.
"""

from setuptools import find_namespace_packages, setup

LAYERS = ("models", "inference", "sim", "analysis")


def _packages() -> list[str]:
    found = []
    for layer in LAYERS:
        found.append(f"cbnirl.{layer}")
        # Namespace packages too, so data folders such as sim/assets/worlds are packages.
        subs = find_namespace_packages(where=layer, exclude=["__pycache__", "*.__pycache__"])
        found += [f"cbnirl.{layer}.{sub}" for sub in subs]
    return found


setup(packages=_packages(), package_dir={"cbnirl": "."})
