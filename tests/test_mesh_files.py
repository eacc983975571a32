"""The files a mesh surface refers to (an OBJ's mtllib, an MTL's map_Kd, a glTF's or a .glb's
buffer and image URIs) are held to the mesh file's own rules before trimesh reads any: a FIFO
hung the run, a sparse 3 GB buffer was read whole (3.2 GB resident) before any size limit."""

from __future__ import annotations

import io
import json
import multiprocessing
import os
import resource
import struct
from pathlib import Path

import numpy as np
import pytest

from scenes import load_scene
from scenes.loader import SceneError
from scenes.mesh_files import MAX_MESH_FILE_BYTES, read_mesh_files
from tests.test_mesh_surface import MESH_SURFACE, grid, star4_with, write_obj

#: A refused reference must be refused in well under this (a regression hangs or reads 3 GB).
PROMPT_S = 20.0
HUGE = 3 * 2**30


def _png() -> bytes:
    from PIL import Image

    out = io.BytesIO()
    Image.new("RGB", (2, 2), (200, 100, 50)).save(out, format="PNG")
    return out.getvalue()


def _plane_arrays():
    uv, faces = grid(3, 3)
    return np.column_stack([uv, np.zeros(len(uv))]), uv, faces


def _obj(folder: Path) -> tuple[str, str]:
    """plane.obj -> plane.mtl -> tex.png."""
    positions, uv, faces = _plane_arrays()
    obj = write_obj(folder / "plane.obj", positions, uv, faces)
    obj.write_text("mtllib plane.mtl\nusemtl skin\n" + obj.read_text())
    (folder / "plane.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd tex.png\n")
    (folder / "tex.png").write_bytes(_png())
    return "plane.obj", "plane.mtl"


def _gltf_document(buffer_uri: str | None, byte_length: int) -> dict:
    positions, uv, faces = _plane_arrays()
    nv, nf = len(positions), len(faces)
    buffer = {"byteLength": byte_length} | ({"uri": buffer_uri} if buffer_uri else {})
    return {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}], "images": [{"uri": "tex.png"}],
        "buffers": [buffer],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": nv * 12},
                        {"buffer": 0, "byteOffset": nv * 12, "byteLength": nv * 8},
                        {"buffer": 0, "byteOffset": nv * 20, "byteLength": nf * 12}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": nv, "type": "VEC3",
             "min": positions.min(0).tolist(), "max": positions.max(0).tolist()},
            {"bufferView": 1, "componentType": 5126, "count": nv, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5125, "count": nf * 3, "type": "SCALAR"}],
    }


def _buffer() -> bytes:
    positions, uv, faces = _plane_arrays()
    uv = uv * (1, -1) + (0, 1)  # glTF's v runs down
    return (positions.astype("<f4").tobytes() + uv.astype("<f4").tobytes() + faces.astype("<u4").tobytes())


def _gltf(folder: Path) -> tuple[str, str]:
    """plane.gltf -> plane.bin, tex.png."""
    data = _buffer()
    (folder / "plane.bin").write_bytes(data)
    (folder / "tex.png").write_bytes(_png())
    (folder / "plane.gltf").write_text(json.dumps(_gltf_document("plane.bin", len(data))))
    return "plane.gltf", "plane.bin"


def _glb(folder: Path) -> tuple[str, str]:
    """plane.glb (its JSON chunk only) -> plane.bin, tex.png."""
    data = _buffer()
    (folder / "plane.bin").write_bytes(data)
    (folder / "tex.png").write_bytes(_png())
    text = json.dumps(_gltf_document("plane.bin", len(data))).encode()
    text += b" " * (-len(text) % 4)
    head = struct.pack("<5I", 0x46546C67, 2, 20 + len(text), len(text), 0x4E4F534A)
    (folder / "plane.glb").write_bytes(head + text)
    return "plane.glb", "plane.bin"


def _ply(folder: Path) -> tuple[str, str]:
    """plane.ply (ASCII) -> tex.png."""
    positions, uv, faces = _plane_arrays()
    rows = [" ".join(f"{x:g}" for x in (*p, *t)) for p, t in zip(positions, uv)]
    rows += ["3 " + " ".join(str(i) for i in f) for f in faces]
    (folder / "plane.ply").write_text(
        "ply\nformat ascii 1.0\ncomment TextureFile tex.png\n"
        f"element vertex {len(positions)}\nproperty float x\nproperty float y\nproperty float z\n"
        "property float s\nproperty float t\n"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n" + "\n".join(rows) + "\n")
    (folder / "tex.png").write_bytes(_png())
    return "plane.ply", "tex.png"


# (kind, writer, which file the reference names: index into (mesh's first reference, tex.png), field)
REFERENCES = [
    ("obj-mtllib", _obj, "first", "surface.file -> mtllib"),
    ("mtl-map_Kd", _obj, "tex.png", "surface.file -> mtllib -> map_Kd"),
    ("glb-buffer", _glb, "first", "surface.file -> buffers[0].uri"),
    ("gltf-buffer", _gltf, "first", "surface.file -> buffers[0].uri"),
    ("gltf-image", _gltf, "tex.png", "surface.file -> images[0].uri"),
    ("ply-texturefile", _ply, "tex.png", "surface.file -> TextureFile"),
]


def _spoil(path: Path, how: str) -> str:
    """Replace ``path`` by something that is not a usable file; the problem the loader must name."""
    path.unlink()
    if how == "fifo":
        os.mkfifo(path)  # opening it blocks until a writer comes: forever
    elif how == "directory":
        path.mkdir()
    elif how == "dev-zero":
        path.symlink_to("/dev/zero")  # endless
        return "lies outside the mesh's folder"
    elif how == "sparse-3gb":
        with open(path, "wb") as f:
            f.truncate(HUGE)  # no disk used; read whole it is 3 GB resident
        return f"is {HUGE:,} bytes (MAX_MESH_FILE_BYTES = {MAX_MESH_FILE_BYTES:,})"
    if how in ("fifo", "directory"):
        return "is not a regular file (a directory, a FIFO or a device)"
    raise AssertionError(how)


def _load_in_child(scene: Path, conn):
    # a memory limit too: a regression that reads the 3 GB file fails instead of swapping
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open("/proc/self/statm") as f:
        mapped = int(f.read().split()[0]) * resource.getpagesize()
    resource.setrlimit(resource.RLIMIT_AS, (mapped + 2**30, hard))
    try:
        load_scene(scene)
        conn.send(("loaded", None, None))
    except SceneError as exc:
        conn.send(("error", exc.field, exc.problem))
    except BaseException as exc:  # anything else is a failure of the test, reported
        conn.send(("crash", type(exc).__name__, str(exc)[:300]))


def load_promptly(scene: Path):
    """``(outcome, field, problem)`` of loading ``scene`` in a forked process, which is killed
    (and the test failed) when it takes more than PROMPT_S."""
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    process = ctx.Process(target=_load_in_child, args=(scene, child), daemon=True)
    process.start()
    child.close()
    ready = parent.poll(PROMPT_S)
    if not ready:
        process.kill()
        process.join()
        pytest.fail(f"loading {scene.name} took more than {PROMPT_S:g} s (killed)")
    result = parent.recv()
    process.join()
    return result


def _scene(folder: Path, mesh_name: str) -> Path:
    path = folder / "scene.toml"
    path.write_text(star4_with(MESH_SURFACE.replace("plane.obj", mesh_name)))
    return path


@pytest.mark.parametrize("how", ["fifo", "directory", "dev-zero", "sparse-3gb"])
@pytest.mark.parametrize("kind, writer, target, field", REFERENCES, ids=[r[0] for r in REFERENCES])
def test_a_reference_that_is_not_a_small_regular_file_is_refused_promptly(tmp_path, kind, writer, target, field, how):
    mesh_name, first = writer(tmp_path)
    name = first if target == "first" else target
    problem = _spoil(tmp_path / name, how)
    outcome, got_field, got_problem = load_promptly(_scene(tmp_path, mesh_name))
    assert (outcome, got_field) == ("error", field), got_problem
    resolved = (tmp_path / name).resolve()
    shown = name if how == "dev-zero" else f"{name} ({resolved})"
    assert got_problem == f"{tmp_path / mesh_name}: {shown} {problem}"


@pytest.mark.parametrize("writer", [_obj, _gltf, _glb, _ply], ids=["obj", "gltf", "glb", "ply"])
def test_a_mesh_with_sound_references_loads_and_every_file_is_counted(tmp_path, writer):
    """The references are read once, by the walk, and trimesh gets them from it: the mesh loads,
    and the walk's total is every file's size (the texture's included)."""
    mesh_name, first = writer(tmp_path)
    scene = load_scene(_scene(tmp_path, mesh_name))
    assert scene.surface.faces.shape == (8, 3)
    files = read_mesh_files(str(tmp_path / mesh_name))
    names = {mesh_name, first, "tex.png"}
    assert set(files.references) == names - {mesh_name}
    assert files.total_bytes == sum((tmp_path / n).stat().st_size for n in names)


def test_references_together_over_the_limit_are_refused(tmp_path, monkeypatch):
    """Each file within the limit, all of them together not: a glTF naming one buffer many times
    has it read as many times."""
    import scenes.mesh_files as mesh_files

    _gltf(tmp_path)
    document = json.loads((tmp_path / "plane.gltf").read_text())
    document["buffers"] *= 40
    (tmp_path / "plane.gltf").write_text(json.dumps(document))
    monkeypatch.setattr(mesh_files, "MAX_MESH_FILE_BYTES", 8000)
    with pytest.raises(SceneError) as info:
        load_scene(_scene(tmp_path, "plane.gltf"))
    assert info.value.field.startswith("surface.file -> buffers[")
    assert "the mesh and the files it refers to come to" in info.value.problem
    assert "(MAX_MESH_FILE_BYTES = 8,000)" in info.value.problem


def test_a_data_uri_counts_by_its_decoded_size(tmp_path, monkeypatch):
    import base64

    import scenes.mesh_files as mesh_files

    _gltf(tmp_path)
    document = json.loads((tmp_path / "plane.gltf").read_text())
    payload = base64.b64encode(b"\0" * 6000).decode()
    document["images"] = [{"uri": "data:image/png;base64," + payload}]
    (tmp_path / "plane.gltf").write_text(json.dumps(document))
    files = read_mesh_files(str(tmp_path / "plane.gltf"))
    assert files.total_bytes == (tmp_path / "plane.gltf").stat().st_size + (tmp_path / "plane.bin").stat().st_size + 6000
    monkeypatch.setattr(mesh_files, "MAX_MESH_FILE_BYTES", files.total_bytes - 1)
    with pytest.raises(SceneError) as info:
        load_scene(_scene(tmp_path, "plane.gltf"))
    assert info.value.field == "surface.file -> images[0].uri"


def test_a_missing_reference_is_refused_not_dropped(tmp_path):
    mesh_name, _ = _obj(tmp_path)
    (tmp_path / "tex.png").unlink()
    with pytest.raises(SceneError) as info:
        load_scene(_scene(tmp_path, mesh_name))
    assert info.value.field == "surface.file -> mtllib -> map_Kd"
    assert info.value.problem == f"{tmp_path / mesh_name}: tex.png: no such file in {tmp_path.resolve()}"


@pytest.mark.parametrize("target, field", [("plane.obj", "surface.file"), ("plane.mtl", "surface.file -> mtllib")])
def test_a_text_mesh_file_that_is_not_utf8_is_refused_naming_it(tmp_path, target, field):
    """Found by ``groovebench fuzz``: trimesh guessed the encoding with charset_normalizer, which
    is not installed (ModuleNotFoundError, exit 3)."""
    mesh_name, _ = _obj(tmp_path)
    path = tmp_path / target
    path.write_bytes(path.read_bytes() + b"# caf\xe9\n")
    with pytest.raises(SceneError) as info:
        load_scene(_scene(tmp_path, mesh_name))
    assert info.value.field == field
    assert "is not UTF-8 (a text mesh file must be UTF-8)" in info.value.problem


def test_a_gltf_index_past_its_vertices_is_refused_naming_the_file(tmp_path):
    """Found by ``groovebench fuzz``: a binary buffer's index past the last vertex was an
    IndexError in trimesh's normals (exit 3)."""
    mesh_name, buffer = _gltf(tmp_path)
    data = bytearray((tmp_path / buffer).read_bytes())
    data[-4:] = (10**6).to_bytes(4, "little")  # the last index of the last triangle
    (tmp_path / buffer).write_bytes(bytes(data))
    with pytest.raises(SceneError) as info:
        load_scene(_scene(tmp_path, mesh_name))
    assert info.value.field == "surface.file"
    assert info.value.problem == f"{tmp_path / mesh_name}: a triangle refers to vertex 1,000,000, of 9 vertices"
