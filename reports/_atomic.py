"""Atomic file replacement: write to a temp file in the target's folder, then ``os.replace``."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path, suffix: str = ""):
    """Yield a temporary path next to ``path``; on success it replaces ``path`` atomically, on
    any exception it is removed and ``path`` (if it existed) is left untouched."""
    target = Path(path)
    folder = target.parent
    if not folder.is_dir():
        raise ValueError(f"path: folder {str(folder)!r} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f"{suffix}.tmp", dir=folder)
    os.close(fd)
    # mkstemp makes the file private (0600); what replaces a report must be readable like any
    # file the user writes.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path, mode: str = "w", encoding: str | None = "utf-8"):
    """Like ``open(path, mode)``, but the file appears at ``path`` only when the block succeeds."""
    with atomic_path(path) as tmp:
        kwargs = {} if "b" in mode else {"encoding": encoding}
        with open(tmp, mode, **kwargs) as fp:
            yield fp
            fp.flush()
            os.fsync(fp.fileno())
