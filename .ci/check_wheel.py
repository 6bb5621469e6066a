"""Check a built wheel: package data and the ``py.typed`` markers inside, only ``cbnirl.*``
packages, and it imports on its own.

The wheel is unpacked into a temporary folder and imported with ``python -S`` (so the editable
install's path hook in site-packages is not active), from a neutral working directory.
"""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

LAYERS = ("models", "inference", "sim", "analysis")
# PEP 561: each layer is typed, so type checkers read its annotations.
REQUIRED = ("cbnirl/sim/assets/worlds/semicircle.json",) + tuple(
    f"cbnirl/{layer}/py.typed" for layer in LAYERS
)
PROBE = """
import sys, cbnirl.sim, cbnirl.analysis.cli.main
from cbnirl.sim.plane.builtins import semicircle
assert cbnirl.sim.__file__.startswith(sys.argv[1]), cbnirl.sim.__file__
assert not any(m in sys.modules for m in ("models", "inference", "sim", "analysis"))
print("wheel imports from", sys.argv[1], "and loads", semicircle().name)
assert cbnirl.analysis.cli.main.version() == sys.argv[2], cbnirl.analysis.cli.main.version()
"""


def main(wheel: str) -> int:
    names = zipfile.ZipFile(wheel).namelist()
    missing = [r for r in REQUIRED if r not in names]
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}
    problems = []
    if missing:
        problems.append(f"package data missing from the wheel: {missing}")
    if tops != {"cbnirl"}:
        problems.append(f"top-level entries other than cbnirl: {sorted(tops - {'cbnirl'})}")
    for layer in LAYERS:
        if f"cbnirl/{layer}/__init__.py" not in names:
            problems.append(f"cbnirl.{layer} is not in the wheel")
    if "cbnirl/__init__.py" in names:
        problems.append("cbnirl must stay a namespace (no cbnirl/__init__.py)")
    if problems:
        print("\n".join(problems), file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        zipfile.ZipFile(wheel).extractall(tmp)
        path = f"{tmp}:{sysconfig.get_paths()['purelib']}:{sysconfig.get_paths()['platlib']}"
        env = {"PYTHONPATH": path, "PATH": "/usr/bin:/bin"}
        version = Path(wheel).name.split("-")[1]  # {name}-{version}-{tags}.whl
        probe = [sys.executable, "-S", "-c", PROBE, tmp, version]
        run = subprocess.run(probe, cwd=tmp, env=env, text=True)
        if run.returncode != 0:
            return 1
    print(f"{wheel}: {len(names)} files, package data present")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
