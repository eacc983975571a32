"""The limits a scene (and a command line's ``--size``) must respect, each with its reason.

Every size and count is checked against these before anything is allocated: a scene file is
input from anyone, and numbers past these either exhaust memory or time (a grid of 10^12 cells,
a 224 GiB framebuffer, an O(n^2) check over 8,000 points), or cannot give a finite image in the
renderers' float32 (a light of 1e300 W/sr, a camera at 1e30 m). The loader names the field and
the limit; ``docs/scenes.md`` lists them all (``tests/test_scenes.py`` checks that it does).

Use: ``LIMITS`` maps each name to its ``Limit`` (value, unit, reason); the module-level
constants are the same values, for code. ``image_size_problem(width, height)`` is the one check
of an image size, shared by ``render.resolution`` and the command line's ``--size``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass


@dataclass(frozen=True)
class Limit:
    """One limit: ``value`` in ``unit``, and why it is what it is."""

    value: float
    unit: str
    reason: str


LIMITS: dict[str, Limit] = {
    # --- the scene file
    "MAX_SCENE_FILE_BYTES": Limit(4 * 2**20, "bytes", "the largest catalogue scene is 9 KB; the whole "
                                  "file is read before parsing, so its size is checked first"),
    "MAX_NESTING": Limit(32, "levels", "a valid scene nests 5 levels deep (file, profiles, a profile, points, a point); the TOML parser "
                         "recurses per level, and Python's stack would overflow near 1,000"),
    "MAX_STRING_CHARS": Limit(4096, "characters", "descriptions and reasons are prose; longer strings only "
                              "inflate records and messages"),
    # --- names (they become file and folder names of outputs)
    "MAX_NAME_CHARS": Limit(64, "characters", "names of scenes, views, lights, materials, profiles and "
                            "grooves become file names; 64 keeps any output path far below the 255-byte "
                            "name limit of common file systems"),
    # --- images
    "MAX_IMAGE_SIDE": Limit(8192, "pixels", "half of the 16,384 that OpenGL 4.5 guarantees for a "
                            "framebuffer side (llvmpipe's limit): a 20000x1 framebuffer is incomplete"),
    "MIN_IMAGE_SIDE": Limit(8, "pixels", "SSIM's 7x7 window needs 7 pixels a side, and the interior "
                            "masks drop a pixel border"),
    "MAX_IMAGE_PIXELS": Limit(3840 * 2160, "pixels", "4K UHD: a comparison holds some 30 float planes per "
                              "pixel (images, AOVs, masks, FLIP maps), about 1 GB here; 100000x100000 "
                              "would ask for 224 GiB"),
    # --- the grid and the tiles
    "MAX_GRID_SIDE": Limit(4096, "cells", "the grid is a texture: 4,096 is well inside every GL "
                           "implementation's texture size"),
    "MAX_GRID_CELLS": Limit(2**20, "cells", "1,048,576 cells: 4 MiB of uint32 grid texture plus the "
                            "per-cell element lists; Table 1's densest grid is 150 x 150"),
    "MAX_TILES": Limit(1024, "tiles (n x m)", "the reference sweeps one solid per groove per tile (plus a "
                       "ring around them); the house uses 17 x 3"),
    "MAX_TILED_ELEMENTS": Limit(10_000, "elements x pattern copies", "the reference CSG unites "
                                "(n + 2)(m + 2) copies of every element, in time and memory that grow "
                                "faster than the count: 4,500 took 24 s and 1.1 GB, 9,680 115 s and "
                                "2.6 GB, 20,480 ran past 128 s at 5.3 GB, 199,988 crashed manifold3d at "
                                "5.2 GB (2 cores); this keeps the CSG within about 2 minutes and 3 GB "
                                "while 10,000 random scratches (the paper's speed claim) and the house "
                                "(95 x 40 = 3,800) still load"),
    "MAX_CELL_ENTRIES": Limit(4_000_000, "(cell, element) pairs", "the packing builds every cell's "
                              "list before it judges one, at 8-9 us and some 30 bytes a pair (0.94 "
                              "million: 8 s; 7.4 million: 58 s, 214 MB; 2 cores): this keeps it within "
                              "40 s. Counted from the footprints' boxes, at load without the cells' "
                              "reach and again with it before packing; 64 elements in each of Table 1's "
                              "150 x 150 cells would be 1.4 million"),
    # --- counts
    "MAX_MATERIALS": Limit(256, "materials", "each is two texels of the data texture and one Mitsuba BSDF"),
    "MAX_PROFILES": Limit(256, "profiles", "each is a block of the data texture"),
    "MAX_GROOVES": Limit(10_000, "grooves", "the densest paper scene has 320 elements in 5 grooves; "
                         "the CSG cost grows with the count"),
    "MAX_ELEMENTS": Limit(20_000, "path segments over all grooves", "every segment is one element "
                          "swept by the CSG and listed in the grid"),
    "MAX_PATH_POINTS": Limit(2048, "points per path", "the self-crossing check is a sweep, but the "
                             "CSG sweeps a path as one solid; the catalogue's longest path has 64"),
    "MAX_PROFILE_POINTS": Limit(64, "points", "the catalogue's richest profile has 10; the CSG sweeps "
                                "every face along every element. (The realtime packing holds fewer, 24 faces, "
                                "and says so itself: a reference-only study may use more.)"),
    "MAX_VIEWS": Limit(32, "views", "every view x light pair is a rendered comparison"),
    "MAX_LIGHTS": Limit(32, "lights", "every view x light pair is a rendered comparison"),
    "MAX_TECHNIQUE_TABLES": Limit(32, "[technique.NAME] tables", "one per registered technique is all a "
                                  "scene can use; the registry names a handful"),
    "MAX_TECHNIQUE_PARAMETERS": Limit(32, "parameters per [technique.NAME] table", "a technique's parameters "
                                      "are its constructor's keyword arguments: the built-in ones take one to three"),
    # --- coordinates
    "MAX_WORLD_COORD": Limit(1e4, "metres", "every world position (camera, target, light, sphere or "
                             "cylinder centre) and length (plane size, radius, height_scale): float32 "
                             "keeps 1e-3 of a groove's 1e-3 m width only within 1e4 of the origin"),
    "MIN_WORLD_LENGTH": Limit(1e-4, "metres", "plane sizes, radii, lengths, height_scale and the "
                              "camera-to-target distance: below this float32 cannot place grooves"),
    "MIN_DIRECTION_NORM": Limit(1e-6, "(unitless)", "an up vector or a light direction shorter than "
                                "this is normalised through a division by nearly zero"),
    "MAX_UV_OVERHANG": Limit(1.0, "groove units", "a path point lies within [-1, 2] in u and v: a groove "
                             "may run past the surface's edge, but one entirely outside it gives Mitsuba "
                             "a material with no geometry"),
    "MAX_PROFILE_HALF_WIDTH": Limit(0.5, "groove units", "a profile's |d|: a groove wider than its tile is "
                                    "not a groove (the catalogue's widest is 0.009)"),
    "MAX_RELIEF": Limit(0.25, "groove units", "a profile's |h|: the catalogue's deepest is 0.005; a height "
                        "of 1e6 grew the CSG to 14 GB. A dig must also stay above the slab's "
                        "underside (-h < thickness)"),
    "MIN_FEATURE": Limit(1e-5, "groove units", "every non-zero profile height, every non-zero step in d "
                         "and every path segment is at least this: ten times the shadow rays' offset "
                         "(scenes.geometry.SHADOW_OFFSET); a lip 1.2e-33 high made a sweep of zero volume "
                         "that the CSG refused (the catalogue's smallest feature is 4e-4)"),
    "MAX_THICKNESS": Limit(1.0, "groove units", "the reference slab's depth: as deep as a tile is wide"),
    "MAX_LIGHT": Limit(1e6, "W/sr or W/m^2", "a point light's intensity or a directional light's "
                       "irradiance: at 1e-4 m the radiance is 1e14, far inside float32's 3.4e38; 1e300 "
                       "is infinite there"),
    # --- mesh files
    "MAX_MESH_FILE_BYTES": Limit(16 * 2**20, "bytes", "a mesh file with every file it refers to "
                                 "(mtllib, map_Kd, TextureFile, glTF buffers and images, data: URIs "
                                 "decoded): the house's walls are 2 KB; trimesh holds some ten times the file in memory, "
                                 "and an archive can unpack to 1,000 times its size (archives are refused "
                                 "by extension)"),
    "MAX_MESH_TRIANGLES": Limit(200_000, "triangles", "the chart checks bin triangles, but the reference "
                                "warps every CSG vertex through the chart"),
}

MESH_SUFFIXES = (".obj", ".ply", ".gltf", ".glb")
"""The mesh formats accepted as ``surface.file``, by (lower-case) extension."""

#: A name: a letter or digit, then letters, digits, '_', '-' or '.' (no '/', no NUL, no leading
#: '.', so never '..' or a hidden file), at most MAX_NAME_CHARS in all.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")

MAX_SCENE_FILE_BYTES = int(LIMITS["MAX_SCENE_FILE_BYTES"].value)
MAX_NESTING = int(LIMITS["MAX_NESTING"].value)
MAX_STRING_CHARS = int(LIMITS["MAX_STRING_CHARS"].value)
MAX_NAME_CHARS = int(LIMITS["MAX_NAME_CHARS"].value)
MAX_IMAGE_SIDE = int(LIMITS["MAX_IMAGE_SIDE"].value)
MIN_IMAGE_SIDE = int(LIMITS["MIN_IMAGE_SIDE"].value)
MAX_IMAGE_PIXELS = int(LIMITS["MAX_IMAGE_PIXELS"].value)
MAX_GRID_SIDE = int(LIMITS["MAX_GRID_SIDE"].value)
MAX_GRID_CELLS = int(LIMITS["MAX_GRID_CELLS"].value)
MAX_TILES = int(LIMITS["MAX_TILES"].value)
MAX_TILED_ELEMENTS = int(LIMITS["MAX_TILED_ELEMENTS"].value)
MAX_CELL_ENTRIES = int(LIMITS["MAX_CELL_ENTRIES"].value)
MAX_MATERIALS = int(LIMITS["MAX_MATERIALS"].value)
MAX_PROFILES = int(LIMITS["MAX_PROFILES"].value)
MAX_GROOVES = int(LIMITS["MAX_GROOVES"].value)
MAX_ELEMENTS = int(LIMITS["MAX_ELEMENTS"].value)
MAX_PATH_POINTS = int(LIMITS["MAX_PATH_POINTS"].value)
MAX_PROFILE_POINTS = int(LIMITS["MAX_PROFILE_POINTS"].value)
MAX_VIEWS = int(LIMITS["MAX_VIEWS"].value)
MAX_TECHNIQUE_TABLES = int(LIMITS["MAX_TECHNIQUE_TABLES"].value)
MAX_TECHNIQUE_PARAMETERS = int(LIMITS["MAX_TECHNIQUE_PARAMETERS"].value)
MAX_LIGHTS = int(LIMITS["MAX_LIGHTS"].value)
MAX_WORLD_COORD = LIMITS["MAX_WORLD_COORD"].value
MIN_WORLD_LENGTH = LIMITS["MIN_WORLD_LENGTH"].value
MIN_DIRECTION_NORM = LIMITS["MIN_DIRECTION_NORM"].value
MAX_UV_OVERHANG = LIMITS["MAX_UV_OVERHANG"].value
MAX_PROFILE_HALF_WIDTH = LIMITS["MAX_PROFILE_HALF_WIDTH"].value
MAX_RELIEF = LIMITS["MAX_RELIEF"].value
MIN_FEATURE = LIMITS["MIN_FEATURE"].value
MAX_THICKNESS = LIMITS["MAX_THICKNESS"].value
MAX_LIGHT = LIMITS["MAX_LIGHT"].value
MAX_MESH_FILE_BYTES = int(LIMITS["MAX_MESH_FILE_BYTES"].value)
MAX_MESH_TRIANGLES = int(LIMITS["MAX_MESH_TRIANGLES"].value)


def image_side_problem(side: str, value: int) -> str | None:
    """What is wrong with an image's ``side`` ('width' or 'height') of ``value`` pixels; None if fine."""
    if value < MIN_IMAGE_SIDE:
        return f"{side} {value} is below MIN_IMAGE_SIDE = {MIN_IMAGE_SIDE} pixels"
    if value > MAX_IMAGE_SIDE:
        return f"{side} {value} is above MAX_IMAGE_SIDE = {MAX_IMAGE_SIDE} pixels"
    return None


def image_size_problem(width: int, height: int) -> str | None:
    """What is wrong with an image of ``width x height`` pixels, naming the limit; None if fine."""
    for side, value in (("width", width), ("height", height)):
        problem = image_side_problem(side, value)
        if problem:
            return problem
    if width * height > MAX_IMAGE_PIXELS:
        return f"{width} x {height} = {width * height:,} pixels is above MAX_IMAGE_PIXELS = {MAX_IMAGE_PIXELS:,}"
    return None


def name_problem(name: str) -> str | None:
    """What is wrong with ``name`` as the name of a scene, view, light, material, profile or groove
    (it may become a file name); None if fine."""
    if len(name) > MAX_NAME_CHARS:
        return f"is {len(name)} characters long (MAX_NAME_CHARS = {MAX_NAME_CHARS})"
    if not NAME_PATTERN.fullmatch(name):
        return (f"{name!r} is not a safe name: a letter or digit, then letters, digits, '_', '-' or '.' "
                f"(it becomes part of output file names)")
    return None
