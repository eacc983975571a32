"""Which pixels of a comparison are judged, and whether the method is within its validity on them.

Both are per pixel, from the geometry the shader actually used: each pixel's base point, its eye
and light rays in the base point's linearisation (``scenes.camera.groove_rays``), the scene's
height band, and the reach each grid cell's list was built with (``PackedScene.cell_reach``).

* *Judged*: the rays' passage through the height band (``scenes.camera.ray_hull``) stays at least
  one pixel's footprint inside the surface's edges, where the reference slab's side walls stand
  (``scenes.camera.clear_of_sides``). A deep slot seen at 70 degrees keeps every pixel whose own
  rays stay clear, instead of losing a margin of the widest reach along every edge.
* *Valid*: the distance the rays travel through the band from the base point,
  ``max(h_max, -h_min) |e| + (h_max - h_min) |l|`` (``e``, ``l``: groove-space (x, y) per unit
  height), and its extents along x and y (the same with ``|e_x|``, ``|l_x|`` and so on) are at
  most the reach of the base point's cell: then that cell lists every element the rays can pass
  over. ``within_validity`` holds when every judged pixel is valid: one pixel that
  may miss an element is a result the method does not vouch for, however large the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.camera import clear_of_sides, groove_rays, pixel_footprint, ray_hull
from scenes.geometry import reach_depth, travel_per_height
from scenes.model import Camera, Light, Scene

#: Relative slack on the reach: a ray at exactly the grid's maximum angle needs exactly the reach,
#: computed along another path of float64 operations.
_REACH_SLACK = 1e-9


@dataclass(frozen=True)
class JudgedPixels:
    """``mask`` (H, W): the pixels judged; ``valid`` (H, W): those whose rays stay within their
    cell's reach (None for a technique without cell lists, such as a normal map: nothing to be
    within); ``travel`` (H, W): the rays' travel through the height band, groove units (NaN where
    no ray is defined); ``reason``: why no pixel is judged, None when some are."""

    mask: np.ndarray
    valid: np.ndarray | None
    travel: np.ndarray
    reason: str | None

    @property
    def validity_fraction(self) -> float | None:
        """Fraction of the judged pixels within validity (None when none is judged, or the
        technique has no cells)."""
        return float(self.valid[self.mask].mean()) if self.mask.any() and self.valid is not None else None


def pattern_cell(scene: Scene, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(iu, iv)``: the grid cell the shader reads at surface coordinates ``uv`` (its
    ``cell_of``: the tile's pattern coordinates, the last tile and the last cell closed)."""
    tiles = np.asarray(scene.surface.tiles, dtype=np.float64)
    xy = uv * tiles
    pattern = xy - np.clip(np.floor(xy), 0, tiles - 1)
    res = np.asarray(scene.grid.resolution)
    cell = np.clip(np.floor(pattern * res).astype(np.int64), 0, res - 1)
    return cell[..., 0], cell[..., 1]


def judge_pixels(scene: Scene, view: Camera, light: Light, base, cell_reach: np.ndarray | None) -> JudgedPixels:
    """The judged pixels of one view under one light and their validity (see the module's text).
    ``base``: the view's ``base_points``; ``cell_reach``: (nv, nu, 3) groove units, the packing's
    (None: a technique without cell lists)."""
    uv, hit = base
    eye_xy, light_xy = groove_rays(scene.surface, view, light, base)
    tiles = np.asarray(scene.surface.tiles, dtype=np.float64)
    hull = ray_hull(uv * tiles, eye_xy, light_xy, scene.h_min, scene.h_max)
    clearance = pixel_footprint(scene.surface, base)
    if not scene.surface.covers_unit_square():
        # A chart cropped out of uv (a mesh's walls, each its own island) meets other charts in
        # the world: at a convex fold (the house's corners) the neighbouring wall's slab stands
        # up to its thickness beyond the fold, inside this chart's grooves, in the reference only.
        # Measured on fig11_house bottom_right: 10 of 15,955 judged pixels at 128 x 128 and 98 of
        # 75,724 at 320 x 240 on its corner's bed joints without this margin.
        clearance = clearance + scene.slab_thickness * travel_per_height(scene.surface, uv, 1.0)[..., 0]
    mask = clear_of_sides(scene.surface, base, hull, clearance)

    eye_depth, light_depth = reach_depth(scene)
    # as the reach: the distance, and the extents along x and along y
    spans = np.concatenate([
        eye_depth * np.linalg.norm(eye_xy, axis=-1, keepdims=True) + light_depth * np.linalg.norm(light_xy, axis=-1, keepdims=True),
        eye_depth * np.abs(eye_xy) + light_depth * np.abs(light_xy)], axis=-1)
    travel = spans[..., 0]
    valid = None
    if cell_reach is not None:
        iu, iv = pattern_cell(scene, np.where(hit[..., None], uv, 0.0))
        valid = hit & np.all(spans <= np.asarray(cell_reach)[iv, iu] * (1 + _REACH_SLACK), axis=-1)

    reason = None
    if not hit.any():
        reason = "the camera sees none of the surface"
    elif not mask.any():
        seen = travel[hit & np.isfinite(travel)]
        reason = (f"no pixel's eye and light rays stay clear of the surface's edges (the slab's side "
                  f"walls): through the height band [{scene.h_min:g}, {scene.h_max:g}] they travel "
                  + (f"{seen.min():.4g} groove units or more" if seen.size else "without bound (a degenerate "
                     "linearisation)"))
    return JudgedPixels(mask=mask, valid=valid, travel=travel, reason=reason)
