"""List where two pip freezes differ: ``compare_pins.py requirements.lock freeze.txt``.

``make check-ranges`` prints what a venv built from pyproject's ranges resolved to, package by
package, against the lock: versions that differ, packages only in one of them. Informational:
it always exits 0 (the tests that follow it decide).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path


def pins(path: str) -> dict[str, str]:
    """``{normalised name: version}`` of the ``name==version`` lines of a freeze file."""
    out = {}
    for line in Path(path).read_text().splitlines():
        name, sep, version = line.strip().partition("==")
        if sep and not line.startswith("#"):
            out[re.sub(r"[-_.]+", "-", name).lower()] = version
    return out


def main(lock: str, freeze: str) -> int:
    a, b = pins(lock), pins(freeze)
    differ = sorted(n for n in a.keys() & b.keys() if a[n] != b[n])
    print(f"{len(a.keys() & b.keys()) - len(differ)} packages as in {lock}; {len(differ)} differ")
    for n in differ:
        print(f"  {n}: {a[n]} in the lock, {b[n]} from the ranges")
    only_lock, only_new = sorted(a.keys() - b.keys()), sorted(b.keys() - a.keys())
    if only_lock:
        print(f"only in {lock}: {', '.join(f'{n}=={a[n]}' for n in only_lock)}")
    if only_new:
        print(f"only from the ranges: {', '.join(f'{n}=={b[n]}' for n in only_new)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
