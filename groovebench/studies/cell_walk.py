"""The paper's alternative to reach lists, counted: walking the grid along a pixel's rays.

The kept packing (``realtime.packing``) lists in each cell every element within the cell's reach
(``scenes.geometry.cell_reach``), so one grid lookup at the base point gathers every element the
pixel's eye and light rays can pass over. The paper (section 3.2) names the alternative: cells
list only the elements whose footprint meets them, and the shader walks the cells along the
rays' projections through the height band. That saves texture memory (the lists shrink to the
footprints) and pays in work: a ray scans the lists of every cell it crosses, and an element
met in several cells is scanned again in each.

This module counts both, per pixel, on the same scene: the elements a first pass scans (the eye
ray's and the light ray's) with the reach lists and with a walk, and the two packings' memory.
A walk's first pass scans the elements listed in the cells its segments cross, an element again
in every cell that lists it; the count leaves out the walk's own steps, and samples a segment at
a sixteenth of a cell (a corner just touched may be missed), so it is low rather than high.
``walk_low``: the eye segment from the band's top ``h_max`` down to the base surface ``h = 0``
and the light segment from there up to ``h_max``, the work of a pixel that meets the base
surface; ``walk_high``: both from the band's bottom ``h_min``, the work of a pixel whose rays
cross the whole band. A later pass of a walk walks again (it has no cell list to mark), where
the reach lists' later passes visit only the elements met. Counts are of the algorithm, the same
on every rasteriser.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from groovebench.judge_mask import pattern_cell
from realtime.packing import pack_scene
from scenes.camera import base_points, groove_rays
from scenes.model import Camera, Light, Scene

#: Samples per cell along a segment: a cell crossed for a sixteenth of its side or less may be
#: missed, which only lowers the walk's count.
SAMPLES_PER_CELL = 16
#: The grid angle a footprint-only packing is built with: its reach is below a millionth of a
#: groove unit, far inside a texel of any grid here.
FOOTPRINT_ANGLE_DEG = 1e-4


def footprint_scene(scene: Scene) -> Scene:
    """``scene`` with a grid whose cells list only the elements whose footprint meets them."""
    return dataclasses.replace(scene, grid=dataclasses.replace(scene.grid, max_angle_deg=FOOTPRINT_ANGLE_DEG))


def cells_crossed(scene: Scene, start: np.ndarray, move: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(N,): the elements listed in the distinct cells of ``start + s move``, ``s`` in [0, 1]
    (groove units, (N, 2) each); ``counts``: (nv, nu) elements listed per cell."""
    res = np.asarray(scene.grid.resolution, dtype=np.float64)
    cells_long = np.abs(move) * res
    samples = int(min(4096, np.ceil(np.nanmax(cells_long.sum(axis=-1), initial=0.0) * SAMPLES_PER_CELL))) + 2
    s = np.linspace(0.0, 1.0, samples)
    points = start[:, None, :] + s[None, :, None] * move[:, None, :]
    pattern = points - np.floor(points)  # the pattern repeats: a walk wraps
    cell = np.clip(np.floor(pattern * res).astype(np.int64), 0, res.astype(np.int64) - 1)
    ids = np.sort(cell[..., 1] * int(res[0]) + cell[..., 0], axis=1)
    first = np.ones(ids.shape, dtype=bool)
    first[:, 1:] = ids[:, 1:] != ids[:, :-1]
    return (counts.reshape(-1)[ids] * first).sum(axis=1)


#: The widest image the walk is counted on (the view's aspect kept): the counts are means over
#: the pixels, which a larger image only samples more finely, and a 1080p image's segments would
#: take gigabytes.
WALK_WIDTH = 480


def walk_view(view: Camera) -> Camera:
    """``view`` at most ``WALK_WIDTH`` pixels wide."""
    width, height = view.resolution
    if width <= WALK_WIDTH:
        return view
    return dataclasses.replace(view, resolution=(WALK_WIDTH, max(1, round(height * WALK_WIDTH / width))))


def walk_counts(scene: Scene, view: Camera, light: Light, reach_packed, walk_packed) -> dict[str, np.ndarray]:
    """Per pixel (image shape; 0 where ``seen`` is false): ``reach``, ``walk_low``, ``walk_high``
    (module text), ``walk_high_eye`` (the eye segment's part of ``walk_high``), and ``seen``: the
    pixels that see the surface with a finite linearisation. ``reach_packed`` / ``walk_packed``:
    ``pack_scene`` of the scene and of ``footprint_scene``."""
    uv, hit = base = base_points(scene.surface, view)
    eye_xy, light_xy = groove_rays(scene.surface, view, light, base)
    seen = hit & np.all(np.isfinite(eye_xy), axis=-1)
    tiles = np.asarray(scene.surface.tiles, dtype=np.float64)
    xy = (uv * tiles)[seen]
    eye, lit = eye_xy[seen], light_xy[seen]
    lights = np.any(lit != 0, axis=-1)
    iu, iv = pattern_cell(scene, uv[seen])
    listed = reach_packed.cell_counts[iv, iu].astype(np.float64)
    counts = walk_packed.cell_counts
    top, bottom = scene.h_max, scene.h_min
    deepest = xy + eye * bottom
    high_eye = cells_crossed(scene, deepest, eye * (top - bottom), counts)
    per_pixel = {
        "reach": listed * (1 + lights),
        "walk_low": cells_crossed(scene, xy, eye * top, counts)
        + np.where(lights, cells_crossed(scene, xy, lit * top, counts), 0),
        "walk_high": high_eye + np.where(lights, cells_crossed(scene, deepest, lit * (top - bottom), counts), 0),
        "walk_high_eye": high_eye,
    }
    out = {"seen": seen}
    for name, values in per_pixel.items():
        image = np.zeros(seen.shape)
        image[seen] = values
        out[name] = image
    return out


def walk_work(scene: Scene, view: Camera, light: Light, reach_packed=None, walk_packed=None) -> dict:
    """``walk_counts``' mean, p95 and max over the seen pixels, and both packings' texture memory
    (KB) and largest list. ``reach_packed`` / ``walk_packed``: as ``walk_counts`` takes them,
    built here when not given."""
    reach_packed = reach_packed or pack_scene(scene)
    walk_packed = walk_packed or pack_scene(footprint_scene(scene))
    counts = walk_counts(scene, view, light, reach_packed, walk_packed)
    seen = counts["seen"]
    return {
        "pixels": int(seen.sum()), "size": list(view.resolution),
        **{name: _stats(counts[name][seen]) for name in ("reach", "walk_low", "walk_high")},
        "reach_kb": reach_packed.memory_kb, "walk_kb": walk_packed.memory_kb,
        "reach_max_cell": reach_packed.max_cell_elements, "walk_max_cell": walk_packed.max_cell_elements,
    }


def _stats(values: np.ndarray) -> dict | None:
    if values.size == 0:
        return None
    return {"mean": float(values.mean()), "p95": float(np.percentile(values, 95)), "max": float(values.max())}
