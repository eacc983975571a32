"""The paper's two textures (Fig. 3): a grid ("hash") texture and an RGBA32F data texture.

Grid texture: one uint32 per cell (``R32UI``, ``nu x nv``, row ``v``): 0 for an empty cell, else
1 + the data-texel index of the cell's first groove block.

Data texture (``RGBA32F``, texel ``i`` at ``(i % width, i // width)``), in this order:

* per non-empty cell, a run of *groove blocks*, one per element within reach, three texels each:
  ``(a, b, c, ±(profile_offset + 1))`` the centre line ``d = a (u - u0) + b (v - v0) + c``, the
  profile's texel
  offset, negative when another block of the same cell follows (the paper's "next" flag);
  ``(a, b, c, material)`` the start cap half-plane; ``(a, b, c, groove)`` the end cap half-plane.
  The paper stores one texel per groove; the two cap texels are what make ends, corners and
  T-junctions exact instead of relying on hand-set "priority" flags. Every equation is relative
  to its cell's corner ``(u0, v0) = (iu / nu, iv / nv)``: the shader then subtracts nearly equal
  coordinates once, exactly, instead of cancelling ``a u + c`` for every groove, so distances
  carry the float32 rounding of a cell's size (~2e-9), not of the texture's (~6e-8);
* the profiles: a header ``(±point count, internal-face bit mask, d_min, d_max)``, then the points
  two per texel ``(d0, h0, d1, h1)``. A profile with faces shaded with the base surface's
  material (``Profile.face_materials``) has one texel more, just before its header:
  ``(surface-face bit mask, 0, 0, 0)``, and a negative point count says it is there; the header
  has no slot left for it, and profiles without such faces keep their size;
* the materials: ``(albedo rgb, roughness)``, ``(specular rgb, 0)``.

All integers are stored as exact float values (below 2^24), never as reinterpreted bits, so no
driver can canonicalise them. Memory is counted as Table 1 does: ``cells x 4 B + texels x 16 B``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.geometry import Element, cell_reach, footprint_corners, groove_elements, periodic_copies
from scenes.model import Profile, Scene
from scenes.errors import GroovebenchError

GROOVE_BLOCK_TEXELS = 3
MATERIAL_TEXELS = 2
#: The internal- and surface-face masks are exact floats, so a profile may have at most 24 faces.
MAX_PROFILE_FACES = 24
#: The most elements one cell may list: the shader keeps two spans per element and face in
#: registers and compares every candidate with every span, so its cost grows with the square of
#: this; past 64 (at 6 faces: 384 spans) compilers spill or refuse, and a denser scene needs a
#: finer grid.
MAX_CELL_ELEMENTS = 64
_EXACT_INT = 2**24


class PackingError(GroovebenchError, ValueError):
    """A scene that the textures or the shader cannot represent exactly."""


@dataclass(frozen=True)
class PackedScene:
    """The two textures plus what the shader is compiled for.

    ``grid``: (nv, nu) uint32; ``data``: (height, width, 4) float32; ``material_base``: texel index
    of the first material; ``material_index``: name -> index; ``max_cell_elements`` and
    ``max_profile_points``: sizes the shader's arrays are compiled with; ``cell_counts``: (nv, nu)
    elements listed per cell; ``texels_used``: texels holding data (the rest is padding);
    ``cell_reach``: (nv, nu, 3) the reach (groove units: distance, extent along x, along y) each
    cell's list was built with (``scenes.geometry.cell_reach``), ``reach`` the largest distance.
    """

    grid: np.ndarray
    data: np.ndarray
    material_base: int
    material_index: dict[str, int]
    max_cell_elements: int
    max_profile_points: int
    cell_counts: np.ndarray
    texels_used: int
    reach: float
    cell_reach: np.ndarray

    @property
    def grid_res(self) -> tuple[int, int]:
        return (self.grid.shape[1], self.grid.shape[0])

    @property
    def data_res(self) -> tuple[int, int]:
        return (self.data.shape[1], self.data.shape[0])

    @property
    def memory_bytes(self) -> int:
        """Table 1's accounting: 4 bytes a cell plus 16 bytes a data texel (padding included)."""
        return self.grid.size * 4 + self.data.shape[0] * self.data.shape[1] * 16

    @property
    def memory_kb(self) -> float:
        return self.memory_bytes / 1024.0


def cell_lists(scene: Scene, elements: list[Element], reach: float | np.ndarray) -> list[list[list[int]]]:
    """Per cell ``[iv][iu]``, the indices of every element whose footprint lies within ``reach``
    (groove units) of the cell: one number, or per cell (nv, nu), or per cell a distance and the
    extents along u and v (nv, nu, 3), as ``scenes.geometry.cell_reach`` gives.

    Conservative: a cell lists an element when no separating axis separates the cell from the
    footprint by more than the reach: u by more than the extent along u, v along v, the
    footprint quad's edge normals by more than the distance.
    """
    nu, nv = scene.grid.resolution
    lists = [[[] for _ in range(nu)] for _ in range(nv)]
    iu_all = np.arange(nu)
    iv_all = np.arange(nv)
    per_cell = np.asarray(reach, dtype=np.float64)
    per_cell = np.broadcast_to(per_cell if per_cell.ndim == 3 else per_cell[..., None], (nv, nu, 3))
    widest = per_cell[..., 1:].max(axis=(0, 1), initial=0.0)  # along u, along v
    for index, e in enumerate(elements):
        quad = footprint_corners(e)
        lo = np.floor((quad.min(axis=0) - widest) * (nu, nv)).astype(int)
        hi = np.floor((quad.max(axis=0) + widest) * (nu, nv)).astype(int)
        iu = iu_all[max(lo[0], 0): min(hi[0], nu - 1) + 1]
        iv = iv_all[max(lo[1], 0): min(hi[1], nv - 1) + 1]
        if iu.size == 0 or iv.size == 0:
            continue
        gu, gv = np.meshgrid(iu, iv)
        cell_lo = np.stack([gu / nu, gv / nv], axis=-1)
        cell_hi = np.stack([(gu + 1) / nu, (gv + 1) / nv], axis=-1)
        cell_corners = np.stack([
            cell_lo, np.stack([cell_hi[..., 0], cell_lo[..., 1]], -1),
            cell_hi, np.stack([cell_lo[..., 0], cell_hi[..., 1]], -1),
        ], axis=-2)  # (rows, cols, 4, 2)
        edges = np.roll(quad, -1, axis=0) - quad
        axes = [np.array([1.0, 0.0]), np.array([0.0, 1.0])]
        axes += [np.array([-y, x]) / math.hypot(x, y) for x, y in edges]
        near = np.ones(gu.shape, dtype=bool)
        reach_here = per_cell[np.ix_(iv, iu)]  # (rows, cols, 3)
        for k, axis in enumerate(axes):
            q = quad @ axis
            c = cell_corners @ axis
            gap = np.maximum(c.min(axis=-1) - q.max(), q.min() - c.max(axis=-1))
            near &= gap <= reach_here[..., 1 + k if k < 2 else 0]
        for r, cidx in zip(*np.nonzero(near)):
            lists[iv[r]][iu[cidx]].append(index)
    return lists


def cell_local(equation: tuple[float, float, float], origin: tuple[float, float]) -> tuple[float, float, float]:
    """``(a, b, c)`` of ``a u + b v + c`` rewritten for coordinates relative to ``origin``."""
    a, b, c = equation
    return (a, b, c + a * origin[0] + b * origin[1])


def pack_scene(scene: Scene) -> PackedScene:
    """Lay the scene out in the grid and data textures."""
    elements = periodic_copies(scene, groove_elements(scene))
    reaches = cell_reach(scene)
    reach = float(reaches[..., 0].max(initial=0.0))
    lists = cell_lists(scene, elements, reaches)
    nu, nv = scene.grid.resolution

    used_profiles = sorted({e.profile.name for e in elements})
    for name in used_profiles:
        if scene.profiles[name].face_count > MAX_PROFILE_FACES:
            raise PackingError(
                f"{scene.source}: profiles.{name}: {scene.profiles[name].face_count} faces; the "
                f"packed face mask holds at most {MAX_PROFILE_FACES}"
            )
    material_names = sorted(scene.materials)
    material_index = {name: i for i, name in enumerate(material_names)}

    for iv, row in enumerate(lists):
        for iu, cell in enumerate(row):
            if len(cell) > MAX_CELL_ELEMENTS:
                raise PackingError(
                    f"{scene.source}: grid: cell ({iu}, {iv}) lists {len(cell)} elements within reach, the "
                    f"shader is built for at most {MAX_CELL_ELEMENTS}; raise grid.resolution (now "
                    f"{nu}x{nv}) or lower grid.max_angle_deg (now {scene.grid.max_angle_deg:g}, reach "
                    f"{reaches[iv, iu, 0]:.4g} groove units there)"
                )
    n_blocks = sum(len(cell) for row in lists for cell in row)
    profile_offsets = {}
    cursor = n_blocks * GROOVE_BLOCK_TEXELS
    for name in used_profiles:
        cursor += _surface_texels(scene.profiles[name])
        profile_offsets[name] = cursor
        cursor += 1 + math.ceil(len(scene.profiles[name].points) / 2)
    material_base = cursor
    texels_used = material_base + MATERIAL_TEXELS * len(material_names)
    if texels_used >= _EXACT_INT:
        raise PackingError(f"{scene.source}: {texels_used} data texels exceed the exact-integer range 2^24")

    width = max(1, math.ceil(math.sqrt(texels_used)))
    height = math.ceil(texels_used / width)
    data = np.zeros((height * width, 4), dtype=np.float32)
    grid = np.zeros((nv, nu), dtype=np.uint32)
    counts = np.zeros((nv, nu), dtype=np.int32)

    cursor = 0
    for iv in range(nv):
        for iu in range(nu):
            cell = sorted(lists[iv][iu], key=lambda i: (elements[i].groove, elements[i].segment))
            if not cell:
                continue
            grid[iv, iu] = cursor + 1
            counts[iv, iu] = len(cell)
            origin = (iu / nu, iv / nv)
            for k, index in enumerate(cell):
                e = elements[index]
                more = k + 1 < len(cell)
                offset = profile_offsets[e.profile.name] + 1
                data[cursor] = (*cell_local(e.line, origin), -offset if more else offset)
                data[cursor + 1] = (*cell_local(e.cap_start, origin), material_index[scene.grooves[e.groove].material])
                data[cursor + 2] = (*cell_local(e.cap_end, origin), e.groove)
                cursor += GROOVE_BLOCK_TEXELS

    for name in used_profiles:
        p = scene.profiles[name]
        mask = sum(1 << j for j, c in enumerate(p.face_classes) if c == "internal")
        base = profile_offsets[name]
        count = len(p.points)
        if p.surface_faces():
            data[base - 1] = (sum(1 << j for j in p.surface_faces()), 0.0, 0.0, 0.0)
            count = -count
        data[base] = (count, mask, p.d_min, p.d_max)
        flat = np.array(p.points, dtype=np.float64).ravel()
        flat = np.concatenate([flat, np.zeros((-len(flat)) % 4)])
        data[base + 1: base + 1 + len(flat) // 4] = flat.reshape(-1, 4)

    for name, i in material_index.items():
        m = scene.materials[name]
        data[material_base + MATERIAL_TEXELS * i] = (*m.albedo, m.roughness)
        data[material_base + MATERIAL_TEXELS * i + 1] = (*m.specular, 0.0)

    return PackedScene(
        grid=grid,
        data=data.reshape(height, width, 4),
        material_base=material_base,
        material_index=material_index,
        max_cell_elements=int(counts.max(initial=0)),
        max_profile_points=max([len(scene.profiles[n].points) for n in used_profiles], default=2),
        cell_counts=counts,
        texels_used=texels_used,
        reach=reach,
        cell_reach=reaches,
    )


def _surface_texels(profile: Profile) -> int:
    """Texels before the profile's header: its surface-face mask, where it has such faces."""
    return 1 if profile.surface_faces() else 0


def decode_cell(packed: PackedScene, iu: int, iv: int) -> list[dict]:
    """The groove blocks of one cell, read back from the textures as the shader reads them.

    Line and cap equations are as stored: relative to the cell's corner ``origin``."""
    first = int(packed.grid[iv, iu])
    if first == 0:
        return []
    data = packed.data.reshape(-1, 4)
    blocks, cursor = [], first - 1
    while True:
        line, cap0, cap1 = data[cursor], data[cursor + 1], data[cursor + 2]
        header = data[int(abs(line[3])) - 1]
        n_points = int(abs(header[0]))
        surface_mask = int(data[int(abs(line[3])) - 2][0]) if header[0] < 0 else 0
        flat = data[int(abs(line[3])): int(abs(line[3])) + math.ceil(n_points / 2)].ravel()[: 2 * n_points]
        blocks.append({
            "origin": (iu / packed.grid_res[0], iv / packed.grid_res[1]),
            "line": tuple(float(x) for x in line[:3]),
            "cap_start": tuple(float(x) for x in cap0[:3]),
            "cap_end": tuple(float(x) for x in cap1[:3]),
            "material": int(cap0[3]),
            "groove": int(cap1[3]),
            "points": [tuple(float(x) for x in flat[2 * j: 2 * j + 2]) for j in range(n_points)],
            "internal_mask": int(header[1]),
            "surface_mask": surface_mask,
        })
        if line[3] > 0:
            return blocks
        cursor += GROOVE_BLOCK_TEXELS
