"""Content hashes of scenes, and the on-disk cache of reference renders keyed by them.

A reference render is a pure function of the scene's content, the view and light, the sampling
(mode, spp, seed, resolution), the Mitsuba/drjit build and variant, the versions of the libraries
that build the true mesh, and the code that renders it.
All of these go into the key, so a cached frame is reused exactly when a new render would give
the same pixels, and an unchanged scene is never rendered twice.

Where: ``$GROOVEBENCH_CACHE/reference/<hash>.npz``, default ``~/.cache/groovebench/reference``;
``GROOVEBENCH_CACHE=off`` turns the cache off. Entries are written atomically (a killed run
leaves no half-written entry) and an unreadable entry is treated as absent and rewritten.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import json
import os
import warnings
from pathlib import Path

import numpy as np

from reports._atomic import atomic_open
from scenes.frames import Frame
from scenes.model import Camera, Light, Scene

#: Bump when the entry layout or the meaning of a key part changes.
CACHE_FORMAT = 1
CACHE_ENV = "GROOVEBENCH_CACHE"
_ROOT = Path(__file__).resolve().parent.parent
#: Fields that do not change a single pixel of the reference: the file name, prose, the accuracy
#: bounds, and the real-time techniques' parameters.
_NOT_CONTENT = ("source", "description", "tolerances", "technique_params")
_AOVS = ("hit", "position", "normal", "lit", "groove")


def _canonical(obj):
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        # Fields at their default are left out, so a new model field with a default leaves the
        # hash of every existing scene as it was; so are fields left out of comparison (a mesh
        # surface's arrays and file name: its compared digest stands for the arrays).
        fields = {f.name: _canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                  if f.compare and not _is_default(obj, f)}
        return {"__type__": type(obj).__name__, **fields}
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return repr(obj)


def _is_default(obj, f: dataclasses.Field) -> bool:
    if not f.init:
        return False  # computed in __post_init__ (MeshSurface.digest): content, always hashed
    if f.default is not dataclasses.MISSING:
        default = f.default
    elif f.default_factory is not dataclasses.MISSING:
        default = f.default_factory()
    else:
        return False
    value = getattr(obj, f.name)
    # A default that __post_init__ fills in (Profile.face_materials: one per face) counts as the
    # value it becomes.
    return value == default or value == getattr(dataclasses.replace(obj, **{f.name: default}), f.name)


def scene_content_hash(scene: Scene) -> str:
    """SHA-256 (hex) of the parsed scene model, without its file name, description and
    tolerances: the same for every file that describes the same geometry, views and lights."""
    model = _canonical(scene)
    for key in _NOT_CONTENT:
        model.pop(key, None)
    text = json.dumps(model, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def reference_code_hash() -> str:
    """SHA-256 of the sources a reference render depends on (reference/, scenes/): a fix there
    must not be hidden by renders cached before it."""
    digest = hashlib.sha256()
    for folder in ("reference", "scenes"):
        for path in sorted((_ROOT / folder).glob("*.py")):
            if path.name == "tolerances.py":  # bounds, not rendering
                continue
            digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


#: The libraries that build the true mesh a reference traces: a new release may cut or
#: triangulate it otherwise (manifold3d 4.0 moved star8's reference by a rel_rmse of 1.1e-3 against
#: 3.5), so a render cached under one must not stand for the other's.
MESH_LIBRARIES = ("manifold3d", "trimesh")


def mesh_library_versions() -> dict[str, str]:
    return {name: importlib.metadata.version(name) for name in MESH_LIBRARIES}


def cache_dir() -> Path | None:
    """The reference cache folder, or None when ``GROOVEBENCH_CACHE=off``."""
    value = os.environ.get(CACHE_ENV, "")
    if value.lower() in ("off", "0", "no", "false"):
        return None
    base = Path(value).expanduser() if value else Path.home() / ".cache" / "groovebench"
    return base / "reference"


def reference_key(scene: Scene, view: Camera, light: Light, mode: str, spp: int, seed: int) -> str:
    from reference.mitsuba_scene import versions

    parts = {
        "format": CACHE_FORMAT,
        "scene": scene_content_hash(scene),
        "view": view.name,
        "light": light.name,
        "mode": mode,
        # center mode is one ray per pixel centre: spp and seed do not apply
        "spp": spp if mode == "area" else 1,
        "seed": seed if mode == "area" else 0,
        "resolution": list(view.resolution),
        "versions": versions(),
        "mesh_versions": mesh_library_versions(),
        "code": reference_code_hash(),
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def load(key: str) -> Frame | None:
    folder = cache_dir()
    if folder is None:
        return None
    path = folder / f"{key}.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {k: data[k] for k in ("radiance", *_AOVS) if k in data.files}
    except Exception as exc:  # a damaged entry is a miss, never a wrong frame
        warnings.warn(f"{path}: unreadable reference cache entry ({exc}); rendering again")
        return None
    return Frame(samples=int(meta["samples"]), timings=meta["timings"], info={**meta["info"], "cached": "true"},
                 **arrays)


def store(key: str, frame: Frame) -> None:
    folder = cache_dir()
    if folder is None:
        return
    folder.mkdir(parents=True, exist_ok=True)
    arrays = {"radiance": frame.radiance}
    if frame.has_aovs:
        arrays.update({k: getattr(frame, k) for k in _AOVS})
    meta = json.dumps({"samples": frame.samples, "timings": frame.timings,
                       "info": {k: str(v) for k, v in frame.info.items()}})
    with atomic_open(folder / f"{key}.npz", "wb") as fp:
        np.savez_compressed(fp, meta=np.array(meta), **arrays)


def cached_reference(scene: Scene, view: Camera, light: Light, mode: str, spp: int, seed: int, render) -> Frame:
    """``render()``'s frame, from the cache when an identical render was made before."""
    key = reference_key(scene, view, light, mode, spp, seed)
    frame = load(key)
    if frame is None:
        frame = render()
        store(key, frame)
    return frame
