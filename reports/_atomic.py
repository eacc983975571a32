"""Atomic file replacement (write to a temp file in the target's folder, then ``os.replace``),
and the containment check every output path built from names goes through (``inside``)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from scenes.errors import GroovebenchError


class OutputPathError(GroovebenchError, ValueError):
    """An output path that would lie outside its output folder, or a name that is not one plain
    path component."""


def inside(root, *names: str) -> Path:
    """``root / names[0] / names[1] / ...``, refused (``OutputPathError``) unless each name is one
    plain path component (not empty, '.' or '..', no '/' or NUL) and the joined path, symlinks
    resolved, lies inside ``root`` (resolved). Scene files' names are checked by the loader too;
    this is the writers' own check, for scenes built in code and anything the loader lets by."""
    path = Path(root)
    for name in names:
        name = str(name)
        if name in ("", ".", "..") or "/" in name or "\0" in name:
            raise OutputPathError(f"output name {name!r}: must be one plain file or folder name "
                                  f"(not empty, '.' or '..', no '/'): it would not stay inside {str(root)!r}")
        path = path / name
    base = Path(os.path.realpath(root))
    real = Path(os.path.realpath(path))
    if real != base and base not in real.parents:
        raise OutputPathError(f"output path {str(path)!r} resolves to {str(real)!r}, outside its folder "
                              f"{str(base)!r} (a symbolic link?)")
    return path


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
