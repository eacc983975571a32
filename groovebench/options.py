"""Option values of the command line, shared by ``groovebench.cli`` and the studies that register
their own subcommand (``groovebench fuzz``): each is an argparse ``type=`` that refuses what the
command cannot use with ``argparse.ArgumentTypeError``, which the parser reports as
``groovebench: option --x: PROBLEM`` (exit 2) before anything runs. Nothing here creates a file."""

from __future__ import annotations

import argparse
import math
import os
import re
from pathlib import Path

#: Kernel interfaces mounted as file systems: nothing of ours belongs there (/proc, /sys, /dev).
SPECIAL_FILESYSTEMS = frozenset({
    "proc", "sysfs", "devtmpfs", "devpts", "cgroup", "cgroup2", "debugfs", "tracefs", "securityfs",
    "pstore", "bpf", "configfs", "fusectl", "mqueue", "hugetlbfs", "efivarfs", "binfmt_misc", "nsfs",
    "autofs", "rpc_pipefs", "selinuxfs",
})

# ASCII digits only, no spaces: int() and float() would take ' 32 ', '٣٢', '3_2', 'nan' and 'inf'.
_INTEGER = re.compile(r"-?[0-9]{1,9}")
_NUMBER = re.compile(r"([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]{1,3})?")


def count(minimum: int, maximum: int | None = None):
    def parse(text: str) -> int:
        if not _INTEGER.fullmatch(text):
            raise argparse.ArgumentTypeError(f"expected an integer in digits, got {text!r}")
        value = int(text)
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum}, got {value}")
        return value
    return parse


def positive(text: str) -> float:
    """A finite number above 0, in plain decimal notation."""
    if not _NUMBER.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected a number such as 300 or 0.25, got {text!r}")
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number above 0, got {text!r}")
    return value


def filesystem(path: str) -> tuple[str, str] | None:
    """(type, mount point) of the file system that holds ``path`` (absolute, symlinks resolved),
    from ``/proc/self/mountinfo``; None where that cannot be read."""
    try:
        with open("/proc/self/mountinfo", encoding="utf-8", errors="replace") as fp:
            lines = fp.read().splitlines()
    except OSError:
        return None
    found = None
    for line in lines:
        left, _, right = line.partition(" - ")
        fields = left.split()
        if len(fields) < 5 or not right:
            continue
        point = re.sub(r"\\([0-7]{3})", lambda m: chr(int(m[1], 8)), fields[4])  # \040 is a space
        within = path == point or path.startswith(point.rstrip("/") + "/")
        # a later mount over the same point hides the earlier one: '>=' keeps the last
        if within and (found is None or len(point) >= len(found[1])):
            found = (right.split()[0], point)
    return found


def out_folder(text: str) -> Path:
    """An output folder: an existing writable folder, or one that can be created (its nearest
    existing parent is a writable folder), on an ordinary file system. Nothing is created here."""
    if text == "":
        raise argparse.ArgumentTypeError("is empty: name a folder, e.g. out/compare (it is created if missing)")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"{text!r} contains a NUL character")
    path = Path(text)
    try:
        if path.is_symlink() and not path.exists():
            raise argparse.ArgumentTypeError(f"{text} is a symbolic link to nothing")
        if path.exists() and not path.is_dir():
            raise argparse.ArgumentTypeError(f"{text} exists and is not a folder")
        existing = path.absolute()
        while not existing.exists():
            existing = existing.parent
        if not existing.is_dir():
            raise argparse.ArgumentTypeError(f"cannot create {text}: {existing} is not a folder")
        fs = filesystem(os.path.realpath(existing))
        if fs is not None and fs[0] in SPECIAL_FILESYSTEMS:
            raise argparse.ArgumentTypeError(f"{text} is on the {fs[0]} file system mounted at {fs[1]}, "
                                             "a kernel interface that holds no files: choose an ordinary folder")
        if not os.access(existing, os.W_OK | os.X_OK):
            what = f"{text} is not writable" if existing == path.absolute() else \
                f"cannot create {text}: {existing} is not writable"
            raise argparse.ArgumentTypeError(what)
    except OSError as exc:  # a name too long, a loop of links, a folder we may not look into
        raise argparse.ArgumentTypeError(f"{text}: {exc.strerror or exc}") from None
    return path


def report_file(text: str) -> Path:
    """A report file to write: its folder must exist already (a report is one file, so a missing
    folder is far more likely a typo than a wish) and pass ``out_folder``; the file itself, if
    it exists, must be a regular file, which is replaced."""
    if text == "" or text.endswith("/"):
        raise argparse.ArgumentTypeError(f"{text!r} names no file: name one, e.g. reports/cpu/fuzz.md")
    path = Path(text)
    parent = path.parent
    try:
        if not parent.is_dir():
            raise argparse.ArgumentTypeError(f"{text}: its folder {parent} {'is not a folder' if parent.exists() else 'does not exist'}")
        if path.exists() and not path.is_file():
            raise argparse.ArgumentTypeError(f"{text} exists and is not a regular file")
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{text}: {exc.strerror or exc}") from None
    out_folder(str(parent))
    return path
