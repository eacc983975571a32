"""Every file a mesh surface reaches, found and checked before any library reads one.

A mesh file refers to others: an OBJ to its ``mtllib``, an MTL to its ``map_Kd`` textures, a PLY
to its ``comment TextureFile``, a glTF (``.gltf`` or ``.glb``) to its ``buffers[i].uri`` and
``images[i].uri``. trimesh reads each of them whole when it loads the mesh, and opens a FIFO
(which blocks forever) or /dev/zero (which never ends) as readily as a file. So
``read_mesh_files`` walks those references as trimesh parses them, holds every file to the same
rules as the mesh itself (a regular file once symlinks are resolved, inside the mesh's folder,
at most ``MAX_MESH_FILE_BYTES``, and all of them together too, a data: URI counted by its
decoded size) and reads them; ``MeshSurface.load`` then hands trimesh those bytes and a resolver
that serves only them, so trimesh opens nothing itself.

A missing reference is refused as well: trimesh would drop the material silently.
"""

from __future__ import annotations

import json
import os
import reprlib
import stat
from dataclasses import dataclass
from pathlib import Path as FsPath

from scenes.errors import GroovebenchError
from scenes.limits import MAX_MESH_FILE_BYTES, MESH_SUFFIXES

_brief = reprlib.Repr()
_brief.maxstring = 200

#: A .glb's header: magic, version, length, then the first chunk's length and type (JSON).
_GLB_HEADER = 20
_GLB_MAGIC, _GLB_JSON = 0x46546C67, 0x4E4F534A


def brief(text: str) -> str:
    """``text`` cut to 200 characters: a reader's message may quote a whole file."""
    return _brief.repr(text)[1:-1]


class MeshError(GroovebenchError, ValueError):
    """A mesh file that cannot be a surface. ``str()`` reads ``FILE: PROBLEM``, or
    ``FILE: REFERENCE: PROBLEM`` where the problem lies in a file it refers to (``reference``
    such as ``mtllib -> map_Kd`` or ``buffers[0].uri``, '' for the mesh file itself)."""

    def __init__(self, file: str, problem: str, reference: str = ""):
        self.file, self.problem, self.reference = file, problem, reference
        super().__init__(f"{file}: {reference}: {problem}" if reference else f"{file}: {problem}")


@dataclass(frozen=True)
class MeshFiles:
    """A mesh file and everything it refers to, checked and read: ``suffix`` (lower case),
    ``data`` the mesh file's bytes, ``references`` each reference as the file writes it, stripped
    (the name trimesh asks its resolver for) -> that file's bytes, ``total_bytes`` all of them
    together with the data: URIs' decoded sizes."""

    suffix: str
    data: bytes
    references: dict[str, bytes]
    total_bytes: int


class _Walk:
    def __init__(self, file: str):
        self.file = file
        self.folder = FsPath(file).parent.resolve()
        self.references: dict[str, bytes] = {}
        self.total = 0

    def fail(self, reference: str, problem: str):
        raise MeshError(self.file, problem, reference)

    def count(self, reference: str, size: int):
        self.total += size
        if self.total > MAX_MESH_FILE_BYTES:
            self.fail(reference, f"the mesh and the files it refers to come to {self.total:,} bytes or more "
                                 f"(MAX_MESH_FILE_BYTES = {MAX_MESH_FILE_BYTES:,})")

    def read(self, path, reference: str, shown: str) -> bytes:
        """The bytes of ``path`` once it is a regular file (stat follows symlinks) of at most
        MAX_MESH_FILE_BYTES; the type is checked before opening (opening a FIFO blocks, opening
        a device may act), and again on the open file in case it was swapped in between."""
        def check(info):
            if not stat.S_ISREG(info.st_mode):
                self.fail(reference, f"{shown}is not a regular file (a directory, a FIFO or a device)")
            if info.st_size > MAX_MESH_FILE_BYTES:
                self.fail(reference, f"{shown}is {info.st_size:,} bytes (MAX_MESH_FILE_BYTES = {MAX_MESH_FILE_BYTES:,})")
        try:
            info = os.stat(path)
        except FileNotFoundError:
            self.fail(reference, f"{shown}no such file")
        except (OSError, ValueError) as exc:  # a name too long, a NUL byte, a loop of symlinks
            self.fail(reference, f"{shown}cannot be read ({getattr(exc, 'strerror', None) or type(exc).__name__})")
        check(info)
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        except OSError as exc:  # no permission, or gone since the stat
            self.fail(reference, f"{shown}cannot be read ({exc.strerror or type(exc).__name__})")
        with os.fdopen(fd, "rb") as f:
            check(os.fstat(f.fileno()))
            data = f.read(MAX_MESH_FILE_BYTES + 1)
        if len(data) > MAX_MESH_FILE_BYTES:  # it grew after the stat
            self.fail(reference, f"{shown}is over MAX_MESH_FILE_BYTES = {MAX_MESH_FILE_BYTES:,} bytes")
        self.count(reference, len(data))
        return data

    def refer(self, reference: str, name: str) -> bytes:
        """The bytes of the file ``name`` refers to, found as trimesh's resolver finds it (the name
        stripped, else its last part, in the mesh's folder), and kept for that resolver."""
        text = name.strip()
        if not text or "\0" in text:
            self.fail(reference, f"{brief(name)!r} is not a file name")
        try:
            outside = FsPath(text).is_absolute() or not (self.folder / text).resolve().is_relative_to(self.folder)
            candidates = [(self.folder / c).resolve() for c in (text, os.path.split(text)[-1])]
            found = next((p for p in candidates if p.is_relative_to(self.folder) and p.exists()), None)
        except (OSError, RuntimeError) as exc:  # a name too long, a loop of symlinks
            self.fail(reference, f"{brief(text)} cannot be resolved ({getattr(exc, 'strerror', None) or type(exc).__name__})")
        if outside:
            self.fail(reference, f"{brief(text)} lies outside the mesh's folder")
        if found is None:
            self.fail(reference, f"{brief(text)}: no such file in {self.folder}")
        data = self.read(found, reference, f"{brief(text)} ({found}) ")
        self.references[text] = data
        return data


def read_mesh_files(file: str) -> MeshFiles:
    """Check and read ``file`` and every file it refers to (module text); every problem is a
    ``MeshError`` naming the reference. Nothing but regular files within the limits is opened."""
    suffix = FsPath(file).suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(file, f"not one of the accepted formats ({', '.join(MESH_SUFFIXES)})")
    walk = _Walk(file)
    data = walk.read(file, "", "")
    if suffix == ".obj":
        _obj(walk, data)
    elif suffix == ".ply":
        _ply(walk, data)
    else:
        _gltf(walk, data, suffix)
    return MeshFiles(suffix, data, walk.references, walk.total)


def _text(walk: _Walk, reference: str, data: bytes) -> str:
    # UTF-8 or refused: trimesh.util.decode_text guesses any other encoding with
    # charset_normalizer, which is not installed (a non-UTF-8 OBJ was ModuleNotFoundError, exit 3)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        walk.fail(reference, f"byte {exc.start} is not UTF-8 (a text mesh file must be UTF-8)")


def _obj(walk: _Walk, data: bytes):
    # as trimesh.exchange.obj.load_obj: the rest of the line after the first "mtllib"
    text = "\n{}\n".format(_text(walk, "", data).strip().replace("\r\n", "\n")).replace("\\\n", "")
    at = text.find("mtllib")
    if at < 0:
        return
    mtl = walk.refer("mtllib", text[at + 6: text.find("\n", at)])
    # as trimesh.exchange.obj.parse_mtl: every line whose first word is map_Kd
    for line in str.splitlines(_text(walk, "mtllib", mtl).strip()):
        split = line.strip().split()
        if len(split) > 1 and split[0].lower() == "map_kd":
            walk.refer("mtllib -> map_Kd", line[line.lower().index("map_kd") + 6:])


def _ply(walk: _Walk, data: bytes):
    # as trimesh.exchange.ply._parse_header: a header line holding "TextureFile" names an image
    end = data.find(b"end_header")
    for raw in (data if end < 0 else data[:end]).split(b"\n"):
        line = raw.decode("utf-8", errors="replace")
        if "texturefile" in line.lower():
            walk.refer("TextureFile", line[line.lower().index("texturefile") + 11:])


def _gltf(walk: _Walk, data: bytes, suffix: str):
    if suffix == ".glb":
        head = data[:_GLB_HEADER]
        words = [int.from_bytes(head[i:i + 4], "little") for i in range(0, len(head), 4)]
        if len(words) < 5 or words[0] != _GLB_MAGIC or words[4] != _GLB_JSON:
            walk.fail("", "not a readable glb (no glTF header with a JSON chunk)")
        data = data[_GLB_HEADER: _GLB_HEADER + words[3]]
    try:
        document = json.loads(data)
    except (ValueError, RecursionError) as exc:
        walk.fail("", f"not a readable glTF ({type(exc).__name__})")
    if not isinstance(document, dict):
        walk.fail("", "not a readable glTF (not a JSON object)")
    for key in ("buffers", "images"):
        entries = document.get(key, [])
        for i, entry in enumerate(entries if isinstance(entries, list) else []):
            uri = entry.get("uri") if isinstance(entry, dict) else None
            if not isinstance(uri, str):
                continue  # a buffer of the .glb's own binary chunk, an image in a buffer view
            reference = f"{key}[{i}].uri"
            base64 = uri.find("base64,")  # trimesh's test for an embedded (data:) URI
            if base64 >= 0:
                walk.count(reference, (len(uri) - base64 - 7) * 3 // 4)  # decoded, it is held again
            else:
                walk.refer(reference, uri)
