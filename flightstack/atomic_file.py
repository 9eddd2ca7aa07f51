"""Files replaced whole or not at all: the vehicle's saved parameters, the ground station's replay pages, the
reproduction report."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


def write_atomically(path: str | os.PathLike, data: bytes) -> None:
    """Replace ``path`` by a file holding ``data``: written to a temporary file beside it, flushed to the disk, given
    the permissions ``open()`` would give a new file (0o666 less the umask, not ``mkstemp``'s 0o600), then renamed
    over it (``os.replace``, atomic on POSIX and Windows) and the directory synced. Raises OSError, leaving the old
    file (if any) as it was and no temporary file behind."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    if hasattr(os, "O_DIRECTORY"):  # the rename itself survives a power loss
        dir_fd = os.open(path.parent, os.O_DIRECTORY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
