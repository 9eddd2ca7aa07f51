"""Compare what is installed in this environment with the lock (``constraints.txt``).

    python scripts/lock_drift.py constraints.txt

Prints each locked package whose installed version differs (``numpy 2.4.6 -> 2.5.0``) or is
missing, and each installed package the lock does not name (a new dependency), and exits 1
when there is any; 0 when the environment holds exactly the locked versions. ``.ci/run`` runs it in a fresh environment resolved without the lock, so that it
tests the newest versions ``pyproject.toml`` allows whenever they are not the locked ones.
"""

from __future__ import annotations

import re
import sys
from importlib import metadata

UNLOCKED = {"pip", "setuptools", "wheel", "flightstack"}
"""what a virtual environment and the project's own install bring, outside the lock"""


def normalized(name: str) -> str:
    """A package name as PEP 503 compares them."""
    return re.sub(r"[-_.]+", "-", name).lower()


def locked(path: str) -> dict[str, str]:
    """``name==version`` lines of a pip constraints file (comments and markers ignored)."""
    pins = {}
    with open(path) as fh:
        for line in fh:
            match = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)", line)
            if match:
                pins[normalized(match[1])] = match[2]
    return pins


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    installed = {normalized(d.metadata["Name"]): d.version for d in metadata.distributions()}
    pins = locked(argv[0])
    drift = [f"{name} {version} -> {installed.get(name, 'not installed')}"
             for name, version in sorted(pins.items()) if installed.get(name) != version]
    drift += [f"{name} {version} is not in the lock" for name, version in sorted(installed.items())
              if name not in pins and name not in UNLOCKED]
    for line in drift:
        print(f"lock drift: {line}")
    return 1 if drift else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
