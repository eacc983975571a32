"""Reading and validating TOML scene files.

Every problem raises ``SceneError`` naming the file, the field (a dotted path such as
``profiles.v.points[1]``) and what is wrong. Unknown keys are errors too: a typo must not be
silently ignored.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path as FsPath
from typing import Any

from scenes.geometry import GeometryError, groove_elements
from scenes.surfaces import Cylinder, MeshError, MeshSurface, Sphere
from scenes.model import (
    Camera,
    DirectionalLight,
    Grid,
    Groove,
    Material,
    Path,
    Plane,
    PointLight,
    SLAB_MARGIN,
    Profile,
    Scene,
    Tolerance,
    classify_faces,
)
from scenes.errors import GroovebenchError


class SceneError(GroovebenchError, ValueError):
    """A scene file that cannot be used. ``str()`` reads ``FILE: FIELD: PROBLEM``."""

    def __init__(self, source: str, field: str, problem: str):
        self.source, self.field, self.problem = source, field, problem
        super().__init__(f"{source}: {field}: {problem}")


class _Reader:
    def __init__(self, source: str):
        self.source = source

    def fail(self, field: str, problem: str):
        raise SceneError(self.source, field, problem)

    def table(self, data: Any, field: str, required: set[str], optional: set[str] = frozenset()):
        if not isinstance(data, dict):
            self.fail(field, f"expected a table, got {type(data).__name__}")
        for key in sorted(required - data.keys()):
            self.fail(_join(field, key), "missing key")
        for key in sorted(data.keys() - required - set(optional)):
            self.fail(_join(field, key), f"unknown key (allowed: {', '.join(sorted(required | set(optional)))})")
        return data

    def number(self, value: Any, field: str, lo: float = -math.inf, hi: float = math.inf,
               lo_open: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(field, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            self.fail(field, f"must be finite, got {value}")
        if value < lo or (lo_open and value == lo) or value > hi:
            bound = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
            self.fail(field, f"must lie in {bound}, got {value:g}")
        return value

    def vector(self, value: Any, field: str, n: int, **bounds) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            self.fail(field, f"expected a list of {n} numbers, got {value!r}")
        return tuple(self.number(x, f"{field}[{i}]", **bounds) for i, x in enumerate(value))

    def integer(self, value: Any, field: str, lo: int = 1) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            self.fail(field, f"expected an integer >= {lo}, got {value!r}")
        return value

    def string(self, value: Any, field: str) -> str:
        if not isinstance(value, str) or not value:
            self.fail(field, f"expected a non-empty string, got {value!r}")
        return value


def _join(field: str, key: str) -> str:
    return f"{field}.{key}" if field else key


def load_scene(path: str | FsPath) -> Scene:
    """Read and validate one scene file."""
    path = FsPath(path)
    source = str(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise SceneError(source, "<file>", "no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(source, "<file>", f"not valid TOML: {exc}") from None
    return scene_from_dict(data, source, default_name=path.stem)


def scene_from_dict(data: dict, source: str = "<memory>", default_name: str = "scene") -> Scene:
    r = _Reader(source)
    r.table(data, "", {"surface", "materials", "views", "lights"},
            {"name", "description", "profiles", "grooves", "grid", "render", "tolerances"})

    materials = {name: _material(r, name, m) for name, m in _named_tables(r, data["materials"], "materials").items()}
    if not materials:
        r.fail("materials", "needs at least one material")
    profiles = {name: _profile(r, name, p) for name, p in _named_tables(r, data.get("profiles", {}), "profiles").items()}

    render = r.table(data.get("render", {}), "render", set(), {"resolution"})
    resolution = tuple(int(x) for x in r.vector(render.get("resolution", [256, 256]), "render.resolution", 2, lo=1))

    surface = _surface(r, data["surface"], materials)
    grooves = tuple(_groove(r, i, g, materials, profiles) for i, g in enumerate(_list(r, data.get("grooves", []), "grooves")))
    views = tuple(_camera(r, i, v, resolution) for i, v in enumerate(_list(r, data["views"], "views", nonempty=True)))
    lights = tuple(_light(r, i, lt) for i, lt in enumerate(_list(r, data["lights"], "lights", nonempty=True)))
    _unique(r, "views", [v.name for v in views])
    _unique(r, "lights", [lt.name for lt in lights])
    _unique(r, "grooves", [g.name for g in grooves])

    grid_data = r.table(data.get("grid", {}), "grid", set(), {"resolution", "max_angle_deg"})
    grid = Grid(
        resolution=tuple(r.integer(x, f"grid.resolution[{i}]") for i, x in enumerate(_pair(r, grid_data.get("resolution", [32, 32]), "grid.resolution"))),
        max_angle_deg=r.number(grid_data.get("max_angle_deg", 80.0), "grid.max_angle_deg", 0.0, 89.0),
    )
    tolerances = _tolerances(r, data.get("tolerances", {}))

    scene = Scene(
        name=r.string(data.get("name", default_name), "name"),
        description=str(data.get("description", "")),
        surface=surface,
        materials=materials,
        profiles=profiles,
        grooves=grooves,
        views=views,
        lights=lights,
        grid=grid,
        tolerances=tolerances,
        source=source,
    )
    try:
        groove_elements(scene)
    except GeometryError as exc:
        r.fail(f"grooves[{exc.groove}].path", str(exc))
    _check_slab(r, scene)
    return scene


def _check_slab(r: _Reader, scene: Scene) -> None:
    """The reference's slab (``Scene.slab_thickness``: ``surface.thickness``, deepened under the
    deepest groove) must be thinner than the surface's radius of curvature (a mesh's: the radius
    over which its normals turn), or its underside, offset against the normals, folds over
    itself. The field named is the one that sets the slab: the thickness, or the deepest
    profile's points."""
    surface = scene.surface
    if surface.kind == "plane":
        return
    radius = surface.bend_radius if surface.kind == "mesh" else surface.radius
    k = surface.height_scale
    slab = scene.slab_thickness
    if slab * k < radius:
        return
    if slab == surface.thickness:
        r.fail("surface.thickness", f"the slab ({slab * k:g} m) must be thinner than the radius of curvature "
                                    f"({radius:g} m)")
    deepest = min((g.profile for g in scene.grooves), key=lambda name: scene.profiles[name].h_min)
    depth = -scene.profiles[deepest].h_min
    r.fail(f"profiles.{deepest}.points", f"depth {depth:g} groove units ({depth * k:g} m) needs a reference slab of "
                                         f"{slab:g} groove units ({slab * k:g} m: 1 + {SLAB_MARGIN:g} times the depth), "
                                         f"which must be thinner than the surface's radius of curvature ({radius:g} m)")


def _named_tables(r: _Reader, value: Any, field: str) -> dict:
    if not isinstance(value, dict):
        r.fail(field, f"expected a table of named entries, got {type(value).__name__}")
    return value


def _list(r: _Reader, value: Any, field: str, nonempty: bool = False) -> list:
    if not isinstance(value, list):
        r.fail(field, f"expected an array of tables, got {type(value).__name__}")
    if nonempty and not value:
        r.fail(field, "needs at least one entry")
    return value


def _pair(r: _Reader, value: Any, field: str) -> list:
    if not isinstance(value, list) or len(value) != 2:
        r.fail(field, f"expected a list of 2 values, got {value!r}")
    return value


def _unique(r: _Reader, field: str, names: list[str]) -> None:
    seen = set()
    for i, name in enumerate(names):
        if name in seen:
            r.fail(f"{field}[{i}].name", f"duplicate name '{name}'")
        seen.add(name)


def _material(r: _Reader, name: str, m: Any) -> Material:
    f = f"materials.{name}"
    r.table(m, f, {"albedo"}, {"specular", "roughness"})
    return Material(
        name=name,
        albedo=r.vector(m["albedo"], f"{f}.albedo", 3, lo=0.0, hi=1.0),
        specular=r.vector(m.get("specular", [0.0, 0.0, 0.0]), f"{f}.specular", 3, lo=0.0, hi=1.0),
        roughness=r.number(m.get("roughness", 0.5), f"{f}.roughness", 0.0, 1.0, lo_open=True),
    )


def _profile(r: _Reader, name: str, p: Any) -> Profile:
    f = f"profiles.{name}"
    r.table(p, f, {"points"}, {"faces", "face_materials"})
    raw = p["points"]
    if not isinstance(raw, list) or len(raw) < 3:
        r.fail(f"{f}.points", f"expected at least 3 [d, h] points, got {raw!r}")
    points = tuple(r.vector(q, f"{f}.points[{i}]", 2) for i, q in enumerate(raw))
    for i in range(1, len(points)):
        if points[i][0] < points[i - 1][0]:
            r.fail(f"{f}.points[{i}]", f"d decreases ({points[i][0]:g} after {points[i - 1][0]:g}): overhangs are not allowed")
        if points[i] == points[i - 1]:
            r.fail(f"{f}.points[{i}]", "repeats the previous point (a zero-length face)")
    if points[0][1] != 0.0 or points[-1][1] != 0.0:
        r.fail(f"{f}.points", "must start and end at h = 0 (on the base surface)")
    if points[0][0] >= points[-1][0]:
        r.fail(f"{f}.points", "the first d must be below the last d")
    classes = classify_faces(points)
    if "faces" in p:
        faces = p["faces"]
        if not isinstance(faces, list) or len(faces) != len(points) - 1:
            r.fail(f"{f}.faces", f"expected {len(points) - 1} classes (one per face), got {faces!r}")
        for j, c in enumerate(faces):
            if c not in ("internal", "external"):
                r.fail(f"{f}.faces[{j}]", f"expected 'internal' or 'external', got {c!r}")
            if c == "external" and min(points[j][1], points[j + 1][1]) < 0:
                r.fail(f"{f}.faces[{j}]", "an external face below h = 0 would silently vanish")
        classes = tuple(faces)
    face_materials = ()  # left out: Profile marks every face "groove"
    if "face_materials" in p:
        face_materials = _face_materials(r, f"{f}.face_materials", p["face_materials"], points)
    return Profile(name=name, points=points, face_classes=classes, face_materials=face_materials)


def _face_materials(r: _Reader, field: str, raw: Any, points: tuple) -> tuple:
    n_faces = len(points) - 1
    if not isinstance(raw, list) or len(raw) != n_faces:
        r.fail(field, f"expected {n_faces} entries (one per face), got {raw!r}")
    for j, m in enumerate(raw):
        if m not in ("groove", "surface"):
            r.fail(f"{field}[{j}]", f"expected 'groove' or 'surface', got {m!r}")
        # Collinear vertical faces are one wall, and a wall has one material: the renderers tell
        # a wall's faces apart by d, never by height.
        if j > 0 and m != raw[j - 1] and points[j - 1][0] == points[j][0] == points[j + 1][0]:
            r.fail(f"{field}[{j}]", f"faces {j - 1} and {j} are one vertical wall (d = {points[j][0]:g}) "
                                    "and must have the same material")
    return tuple(raw)


_SURFACE_KEYS = {
    "plane": ({"type", "size", "material"}, {"height_scale", "thickness", "tiles"}),
    "sphere": ({"type", "center", "radius", "material", "height_scale"}, {"thickness", "tiles"}),
    "cylinder": ({"type", "base_center", "radius", "length", "material", "height_scale"}, {"thickness", "tiles"}),
    "mesh": ({"type", "file", "material", "height_scale"}, {"thickness", "tiles"}),
}


def _surface(r: _Reader, s: Any, materials: dict):
    if not isinstance(s, dict) or "type" not in s:
        r.table(s, "surface", {"type"}, set().union(*[a | b for a, b in _SURFACE_KEYS.values()]))
    kind = s["type"]
    if kind not in _SURFACE_KEYS:
        r.fail("surface.type", f"unknown surface type {kind!r} (known: {', '.join(map(repr, _SURFACE_KEYS))})")
    r.table(s, "surface", *_SURFACE_KEYS[kind])
    material = r.string(s["material"], "surface.material")
    if material not in materials:
        r.fail("surface.material", f"unknown material '{material}' (defined: {', '.join(sorted(materials))})")
    tiles = tuple(r.integer(x, f"surface.tiles[{i}]") for i, x in enumerate(_pair(r, s.get("tiles", [1, 1]), "surface.tiles")))
    thickness = r.number(s.get("thickness", 0.05), "surface.thickness", 0.0, lo_open=True)
    if kind == "plane":
        size = r.vector(s["size"], "surface.size", 2, lo=0.0, lo_open=True)
        return Plane(
            size=size,
            height_scale=r.number(s.get("height_scale", size[0]), "surface.height_scale", 0.0, lo_open=True),
            material=material, thickness=thickness, tiles=tiles,
        )
    height_scale = r.number(s["height_scale"], "surface.height_scale", 0.0, lo_open=True)
    if kind == "mesh":
        # relative to the scene file, so a scene and its mesh move together
        file = FsPath(r.source).parent / r.string(s["file"], "surface.file")
        try:
            mesh = MeshSurface.load(file, height_scale=height_scale, material=material, tiles=tiles, thickness=thickness)
        except MeshError as exc:
            r.fail("surface.file", str(exc))
        if thickness * height_scale >= mesh.bend_radius:
            # as on a sphere: the slab's underside, offset against the normals, would fold over itself
            r.fail("surface.thickness", f"the slab ({thickness * height_scale:g} m) must be thinner than the radius "
                                        f"over which {file.name}'s normals turn ({mesh.bend_radius:g} m)")
        return mesh
    radius = r.number(s["radius"], "surface.radius", 0.0, lo_open=True)
    if kind == "sphere":
        if thickness * height_scale >= radius:
            r.fail("surface.thickness", f"the slab ({thickness * height_scale:g} m) must be thinner than the radius ({radius:g} m)")
        return Sphere(center=r.vector(s["center"], "surface.center", 3), radius=radius, height_scale=height_scale,
                      material=material, tiles=tiles, thickness=thickness)
    return Cylinder(base_center=r.vector(s["base_center"], "surface.base_center", 3), radius=radius,
                    length=r.number(s["length"], "surface.length", 0.0, lo_open=True), height_scale=height_scale,
                    material=material, tiles=tiles, thickness=thickness)


def _groove(r: _Reader, i: int, g: Any, materials: dict, profiles: dict) -> Groove:
    f = f"grooves[{i}]"
    r.table(g, f, {"path", "profile", "material"}, {"name", "closed"})
    profile = r.string(g["profile"], f"{f}.profile")
    if profile not in profiles:
        r.fail(f"{f}.profile", f"unknown profile '{profile}' (defined: {', '.join(sorted(profiles)) or 'none'})")
    material = r.string(g["material"], f"{f}.material")
    if material not in materials:
        r.fail(f"{f}.material", f"unknown material '{material}' (defined: {', '.join(sorted(materials))})")
    raw = g["path"]
    if not isinstance(raw, list) or len(raw) < 2:
        r.fail(f"{f}.path", f"expected at least 2 [u, v] points, got {raw!r}")
    points = tuple(r.vector(q, f"{f}.path[{k}]", 2) for k, q in enumerate(raw))
    for k in range(1, len(points)):
        if points[k] == points[k - 1]:
            r.fail(f"{f}.path[{k}]", "repeats the previous point (a zero-length segment)")
    closed = g.get("closed", False)
    if not isinstance(closed, bool):
        r.fail(f"{f}.closed", f"expected true or false, got {closed!r}")
    return Groove(name=str(g.get("name", f"groove{i}")), path=Path(points, closed), profile=profile, material=material)


def _camera(r: _Reader, i: int, v: Any, resolution: tuple[int, int]) -> Camera:
    f = f"views[{i}]"
    r.table(v, f, {"name", "position", "target"}, {"up", "fov_deg"})
    position = r.vector(v["position"], f"{f}.position", 3)
    target = r.vector(v["target"], f"{f}.target", 3)
    up = r.vector(v.get("up", [0.0, 0.0, 1.0]), f"{f}.up", 3)
    forward = [t - p for t, p in zip(target, position)]
    if all(x == 0 for x in forward):
        r.fail(f"{f}.target", "equals the position")
    cross = (forward[1] * up[2] - forward[2] * up[1], forward[2] * up[0] - forward[0] * up[2], forward[0] * up[1] - forward[1] * up[0])
    if math.hypot(*cross) <= 1e-9 * math.hypot(*forward) * math.hypot(*up):
        r.fail(f"{f}.up", "is parallel to the viewing direction")
    return Camera(
        name=r.string(v["name"], f"{f}.name"),
        position=position,
        target=target,
        up=up,
        fov_deg=r.number(v.get("fov_deg", 40.0), f"{f}.fov_deg", 0.0, 179.0, lo_open=True),
        resolution=resolution,
    )


def _light(r: _Reader, i: int, lt: Any):
    f = f"lights[{i}]"
    r.table(lt, f, {"name", "type"}, {"position", "intensity", "direction", "irradiance"})
    name = r.string(lt["name"], f"{f}.name")
    if lt["type"] == "point":
        r.table(lt, f, {"name", "type", "position", "intensity"})
        return PointLight(name, r.vector(lt["position"], f"{f}.position", 3), r.vector(lt["intensity"], f"{f}.intensity", 3, lo=0.0))
    if lt["type"] == "directional":
        r.table(lt, f, {"name", "type", "direction", "irradiance"})
        direction = r.vector(lt["direction"], f"{f}.direction", 3)
        if all(x == 0 for x in direction):
            r.fail(f"{f}.direction", "must not be zero")
        return DirectionalLight(name, direction, r.vector(lt["irradiance"], f"{f}.irradiance", 3, lo=0.0))
    r.fail(f"{f}.type", f"unknown light type {lt['type']!r} (known: 'point', 'directional')")


def _tolerances(r: _Reader, data: Any) -> dict[str, Tolerance]:
    from scenes.tolerances import DEFAULTS

    r.table(data, "tolerances", set(), set(DEFAULTS))
    out = {}
    for key, t in data.items():
        r.table(t, f"tolerances.{key}", {"value", "reason"})
        out[key] = Tolerance(r.number(t["value"], f"tolerances.{key}.value"), r.string(t["reason"], f"tolerances.{key}.reason"))
    return out
