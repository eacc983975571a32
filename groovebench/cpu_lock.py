"""One machine-wide lock that keeps CPU work away from frame timing.

On llvmpipe a frame is CPU work: while it is timed, anything else running on the machine (the
other pytest-xdist worker rendering, a CSG test) slows the groove shader's 5-50 ms frames far
more than the plain shader's sub-millisecond ones, and the overhead ratio came out 1.5-3x too
high in ``pytest -n 2``. So CPU-heavy work holds this lock shared (every test does, through the
pytest plugin; every comparison does) and frame timing holds it exclusively
(``exclusively``). The lock is reentrant within a process and kept on one open file, because
flock converts the lock of that file: a second file of the same process would deadlock it.

``GROOVEBENCH_TIMING_LOCK`` names the lock file (default: one in the temp folder, shared by every
Groovebench run on the machine).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile

_STATE = {"fp": None, "depth": 0}


def lock_path() -> str:
    return os.environ.get("GROOVEBENCH_TIMING_LOCK") or os.path.join(tempfile.gettempdir(), "groovebench-timing.lock")


@contextlib.contextmanager
def shared():
    """Hold the lock shared (reentrant); yields the open lock file for ``exclusively``."""
    if _STATE["depth"] == 0:
        fp = open(lock_path(), "a")  # closing it (or the process dying) releases the lock
        fcntl.flock(fp, fcntl.LOCK_SH)
        _STATE["fp"] = fp
    _STATE["depth"] += 1
    try:
        yield _STATE["fp"]
    finally:
        _STATE["depth"] -= 1
        if _STATE["depth"] == 0:
            _STATE["fp"].close()
            _STATE["fp"] = None


@contextlib.contextmanager
def exclusively():
    """Hold the lock exclusively (inside ``shared``): nobody else holds it meanwhile."""
    with shared() as fp:
        fcntl.flock(fp, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fp, fcntl.LOCK_SH)
