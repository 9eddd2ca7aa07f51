"""Compare a resolution of ``pyproject.toml`` with the lock (``constraints.txt``).

    python scripts/lock_drift.py constraints.txt [--report REPORT.json]

With ``--report``, the packages of a pip installation report (what ``pip install --dry-run
--ignore-installed --report REPORT.json -e '.[test]'`` would install today, without the lock);
without it, what is installed in this environment. Prints each locked package whose version
differs (``numpy 2.4.6 -> 2.5.0``) or is missing, and each package the lock does not name (a
new dependency), and exits 1 when there is any; 0 when they are exactly the locked versions.
``.ci/run`` resolves without the lock and, when this finds drift, tests those newest versions.
"""

from __future__ import annotations

import json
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


def reported(path: str) -> dict[str, str]:
    """name -> version of what a pip installation report (``--report``) would install."""
    with open(path) as fh:
        report = json.load(fh)
    return {normalized(i["metadata"]["name"]): i["metadata"]["version"] for i in report["install"]}


def main(argv: list[str]) -> int:
    if len(argv) not in (1, 3) or (len(argv) == 3 and argv[1] != "--report"):
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    if len(argv) == 3:
        installed = reported(argv[2])
    else:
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
