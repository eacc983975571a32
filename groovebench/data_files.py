"""Where groovebench finds what it reads: the scene files it ships (the catalogue, the paper's
scenes and the files they reference), the folder its packages lie in, and the checkout of its
repository when it runs from one.

Installed (``pip install .``), the scene files are package data (pyproject.toml's
``[tool.setuptools.package-data]``) found through ``importlib.resources``, beside the code in
site-packages, and there is no checkout: the baselines read by default are the copy of the
checkout's ``baselines/`` the wheel was built with (``committed_baselines``), never written
there; there are no tests to run against patched source (``mutate``) and no history to take
shaders from (``shader-ab`` revisions). From a checkout (setup.sh's editable install, or
``PYTHONPATH`` at the tree) the same calls find the same files in the tree. The checkout is the
one the code was imported from, not the working directory: baselines belong to the code that
made them, and an installed copy may be of another commit than the clone it is run in.

The shaders are ``realtime``'s own package data, found by ``realtime.shaders`` (the renderers do
not import the pipeline).
"""

from __future__ import annotations

import argparse
import importlib.resources
import tomllib
from pathlib import Path

from scenes.errors import GroovebenchError

#: The project's name in pyproject.toml: what tells a checkout from a folder that holds other
#: projects' packages too (site-packages).
PROJECT = "groovebench"
#: Where the wheel holds the checkout's ``baselines/`` (pyproject.toml's package-dir), by its path
#: in the wheel: inside groovebench, since a top-level ``baselines`` would take another project's
#: name. A folder of data without ``__init__.py``: found through ``groovebench``'s folder, as
#: ``importlib.resources`` gives a namespace package no single path.
SHIPPED_BASELINES = "groovebench/committed_baselines"
#: The shipped scene sets (``groovebench scenes``), by name: their folders' repository paths.
SCENE_SETS = {"catalogue": "scenes/catalogue", "paper": "scenes/paper"}


class NotACheckoutError(GroovebenchError):
    """A command that needs the repository's checkout, run from an installed groovebench."""


def package_folder(package: str) -> Path:
    """The folder of one of the project's packages (``scenes``, ``realtime``, ...), installed or
    in the checkout. pip installs a wheel unzipped, so this is a real folder: the scene loader,
    trimesh and Mitsuba read files by path."""
    return Path(importlib.resources.files(package)).resolve()


def packages_root() -> Path:
    """The folder the project's packages lie in: the checkout's root, or site-packages (or a
    ``pip install --target`` folder). Repository paths such as ``scenes/catalogue/flat.toml`` are
    the same below it either way."""
    return package_folder(PROJECT).parent


def shipped(repository_path: str) -> Path:
    """A file of the package data by its path in the repository (``scenes/paper/fig10_top.toml``),
    found in the package it lies in."""
    package, _, inside = repository_path.partition("/")
    return package_folder(package) / inside


def catalogue_folder() -> Path:
    """``scenes/catalogue``: the validation scenes, each with committed baselines."""
    return shipped(SCENE_SETS["catalogue"])


def catalogue_files() -> list[Path]:
    return sorted(catalogue_folder().glob("*.toml"))


def paper_folder() -> Path:
    """``scenes/paper``: the paper's figures and the files they reference (the house's mesh)."""
    return shipped(SCENE_SETS["paper"])


def committed_baselines() -> Path | None:
    """The baselines committed with this code: the checkout's ``baselines/``, else the copy the
    wheel ships (``SHIPPED_BASELINES``); None where there is neither (the packages copied
    without it)."""
    root = checkout()
    if root is not None:
        return root / "baselines"
    folder = shipped(SHIPPED_BASELINES)
    return folder if folder.is_dir() else None


def checkout() -> Path | None:
    """The root of the repository's checkout the code was imported from, or None where
    groovebench is installed: the packages' folder when it holds this project's pyproject.toml
    (a wheel ships none)."""
    root = packages_root()
    try:
        project = tomllib.loads((root / "pyproject.toml").read_text()).get("project", {})
    except (OSError, tomllib.TOMLDecodeError):
        return None
    return root if project.get("name") == PROJECT else None


def require_checkout(command: str, needs: str) -> Path:
    """The checkout's root, or ``NotACheckoutError`` saying that ``command`` needs one (``needs``:
    what for) and where this groovebench is installed."""
    root = checkout()
    if root is None:
        raise NotACheckoutError(f"{command}: needs a checkout of groovebench's repository ({needs}); this "
                                f"groovebench is installed at {packages_root()}: run it from a clone set up "
                                f"with ./setup.sh")
    return root


def add_scenes_parser(sub) -> None:
    """Register ``groovebench scenes``: the paths of the shipped scene files, one a line, so that
    an installed copy's scenes can be named without knowing where pip put them
    (``groovebench compare $(groovebench scenes catalogue)``)."""
    scenes = sub.add_parser("scenes", help="print the paths of the scene files groovebench ships, one a line")
    # a type, not choices: argparse refuses an empty nargs="*" list against choices (Python 3.11)
    scenes.add_argument("sets", nargs="*", type=_scene_set, metavar="SET",
                        help=f"which: {', '.join(sorted(SCENE_SETS))} (default: all)")
    scenes.set_defaults(run=print_scenes)


def _scene_set(name: str) -> str:
    if name not in SCENE_SETS:
        raise argparse.ArgumentTypeError(f"{name!r}: not a scene set; the sets are {', '.join(sorted(SCENE_SETS))}")
    return name


def print_scenes(args) -> int:
    """``groovebench scenes``: writes nothing but standard output."""
    for name in args.sets or sorted(SCENE_SETS):
        for path in sorted(shipped(SCENE_SETS[name]).glob("*.toml")):
            print(path)
    return 0
