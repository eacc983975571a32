"""The cell lists against rays: every element that a ray within the grid's angle meets is listed.

docs/geometry.md, "Reach": a cell must list every element that can change any pixel whose base point lies in it,
for view and light directions up to ``grid.max_angle_deg`` from the normal. Here that is checked
by following rays through the height oracle, not by re-deriving the reach formula: for many
base points and eye / light directions within the angle, the eye ray from the top of the groove
layer down to its first hit on H and the light ray from there up to the top (or to its first
blocker) are sampled, and every element whose solid's height range the ray passes through inside
its footprint must be in the list of the base point's cell (``realtime.packing.cell_lists`` with
``scenes.geometry.reach_radius``, as ``pack_scene`` builds them).

The scene is built so that the contract's worst case happens: a wide, deep trench whose floor
an eye ray reaches far from its base point, and a lipped scratch just past the trench's rim that
the light ray from that floor passes over.
"""

from dataclasses import replace

import numpy as np
import pytest

from realtime.packing import cell_lists
from scenes.geometry import element_footprint, groove_elements, height_field, reach_radius
from scenes.model import Groove, Path, Profile, classify_faces
from tests.conftest import catalogue_scene

STEPS = 400


def trench_scene():
    base = catalogue_scene("lipped_scratch")
    trench_points = ((-0.05, 0.0), (-0.05, -0.003), (0.05, -0.003), (0.05, 0.0))
    profiles = {**base.profiles, "trench": Profile("trench", trench_points, classify_faces(trench_points))}
    [lipped] = base.grooves
    grooves = (Groove("trench", Path(((0.3, -0.1), (0.3, 1.1))), "trench", lipped.material),
               replace(lipped, name="scratch", path=Path(((0.357, -0.1), (0.357, 1.1)))))
    return replace(base, name="trench", profiles=profiles, grooves=grooves)


def _directions(rng, n, max_angle_deg, towards=None):
    """(n, 2) horizontal step per unit height of rays within ``max_angle_deg`` of the normal: half
    uniform over the cone's angles, half close to its edge (and, with ``towards``, its azimuth)."""
    angle = np.radians(np.where(np.arange(n) % 2 == 0, rng.uniform(0, max_angle_deg, n),
                                rng.uniform(max_angle_deg - 5, max_angle_deg, n)))
    azimuth = rng.uniform(0, 2 * np.pi, n)
    if towards is not None:
        azimuth = np.where(np.arange(n) % 2 == 0, azimuth, towards + rng.uniform(-0.2, 0.2, n))
    return np.tan(angle)[:, None] * np.stack([np.cos(azimuth), np.sin(azimuth)], axis=1)


def needed_elements(scene, elements, base, eye, light):
    """Per ray, the set of element indices it passes through within their height range inside
    their footprint, down the eye ray to H and up the light ray to the top or its first blocker."""
    h_lo, h_hi = scene.h_min, scene.h_max
    t = np.linspace(h_hi, h_lo, STEPS)  # the eye ray, by height, from the top down
    pts = base[:, None, :] + t[None, :, None] * eye[:, None, :]
    below = t[None, :] <= height_field(scene, pts.reshape(-1, 2)).reshape(pts.shape[:2])
    first = np.where(below.any(1), below.argmax(1), STEPS - 1)
    hit_h = t[first]
    hit_uv = pts[np.arange(len(base)), first]
    s = np.linspace(0.0, 1.0, STEPS)[1:]
    up = hit_h[:, None] + s[None, :] * (h_hi - hit_h)[:, None]
    lpts = hit_uv[:, None, :] + (up - hit_h[:, None])[..., None] * light[:, None, :]
    blocked = up < height_field(scene, lpts.reshape(-1, 2)).reshape(up.shape) - 1e-9
    reach = np.where(blocked.any(1), blocked.argmax(1), len(s))
    keep_eye = np.arange(STEPS)[None, :] <= first[:, None]
    keep_light = np.arange(len(s))[None, :] <= reach[:, None]
    heights = np.concatenate([np.broadcast_to(t, pts.shape[:2]), up], axis=1)
    points = np.concatenate([pts, lpts], axis=1)
    keep = np.concatenate([keep_eye, keep_light], axis=1)
    needed = np.zeros((len(base), len(elements)), dtype=bool)
    for k, e in enumerate(elements):
        _, inside = element_footprint(e, points.reshape(-1, 2))
        inside = inside.reshape(heights.shape)
        in_band = (heights >= e.profile.h_min) & (heights <= e.profile.h_max)
        needed[:, k] = (inside & in_band & keep).any(1)
    return needed


@pytest.mark.parametrize("name", ["trench", "protrude_dig_crossing", "closed_square"])
def test_every_element_a_ray_meets_is_in_its_cell(name):
    scene = trench_scene() if name == "trench" else catalogue_scene(name)
    elements = groove_elements(scene)
    lists = cell_lists(scene, elements, reach_radius(scene))
    nu, nv = scene.grid.resolution
    rng = np.random.default_rng(7)
    n = 3000
    if name == "trench":
        # base points over the trench; eye rays that descend towards the scratch (their step per
        # unit height points away from it) and light rays that rise towards it
        base = np.stack([rng.uniform(0.25, 0.35, n), rng.uniform(0.2, 0.8, n)], axis=1)
        eye = _directions(rng, n, scene.grid.max_angle_deg, towards=np.pi)
        light = _directions(rng, n, scene.grid.max_angle_deg, towards=0.0)
    else:  # base points around the features at the middle
        base = rng.uniform(0.4, 0.6, (n, 2))
        eye = _directions(rng, n, scene.grid.max_angle_deg)
        light = _directions(rng, n, scene.grid.max_angle_deg)
    needed = needed_elements(scene, elements, base, eye, light)
    cells = np.floor(base * (nu, nv)).astype(int)
    missing = [(tuple(c), k) for c, row in zip(cells, needed) for k in np.flatnonzero(row)
               if k not in lists[c[1]][c[0]]]
    assert not missing, f"{len(missing)} (cell, element) pairs a ray needs are not listed, e.g. {missing[:5]}"
    assert needed.any(1).sum() > n / 20, "the rays meet hardly any element: the test sees nothing"
    if name == "trench":
        scratch = [k for k, e in enumerate(elements) if e.groove == 1]
        far = needed[:, scratch].any(1) & (np.abs(base[:, 0] - 0.357) > 0.05)
        assert far.sum() > 5, "no ray from the trench's far side reaches the scratch: the worst case is not exercised"
