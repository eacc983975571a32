"""Groovebench: the comparison pipeline and the command line. ``groovebench.compare_scene``
(``groovebench.api``) runs a comparison from Python."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("groovebench")
except PackageNotFoundError:  # run from a checkout that was never installed
    __version__ = "0+unknown"


def __getattr__(name):
    # imported on first use: ``import groovebench`` stays cheap (no GL, no Mitsuba)
    if name in ("compare_scene", "Record"):
        from groovebench import api

        return getattr(api, name)
    raise AttributeError(f"module 'groovebench' has no attribute {name!r}")
