"""Every technique's preparation at its documented maximum parameters fits the budget of
reports/cpu/prepare_maxima.md (60 s and 2 GB on 2 cores), by the cost model its maxima were set
from; one step beyond a maximum is refused, naming the technique and the parameter; and the
bakes made cheaper for it bake the same maps as before, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

import realtime.bake as bake
from scenes.geometry import element_footprint, groove_elements
from tests.conftest import catalogue_scene


def _old_height_field(scene, uv, elements=None):
    """``scenes.geometry.height_field`` before it read the profile only inside a footprint."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    elements = groove_elements(scene) if elements is None else elements
    added = np.zeros(len(uv))
    subtracted = np.full(len(uv), np.inf)
    for e in elements:
        d, inside = element_footprint(e, uv)
        if not inside.any():
            continue
        p = e.profile.height_at(d)
        added = np.where(inside, np.maximum(added, p), added)
        internal = np.zeros(len(uv), dtype=bool)
        for lo, hi in e.profile.internal_spans():
            internal |= (d >= lo) & (d <= hi)
        subtracted = np.where(inside & internal, np.minimum(subtracted, p), subtracted)
    return np.minimum(added, subtracted)


@pytest.mark.parametrize("name", ["star8", "dense_cell", "lipped_scratch", "crossing_x_profiles"])
def test_the_cheaper_bakes_bake_the_old_maps_bit_for_bit(name, monkeypatch):
    """The height oracle restricted to each footprint's points, and batches bounded by samples
    rather than rows, against the old oracle in one batch per map: the same heights, normals (every
    mip level) and materials, exactly; and the same maps in batches of one row (the material bake
    once reused its batch's bounds as a loop variable, and skipped grooves by batch)."""
    scene = catalogue_scene(name)
    new = [bake.bake_heights(scene, 32), *bake.bake_levels(scene, 32, 3), bake.bake_materials(scene, 32)]
    monkeypatch.setattr(bake, "height_field", _old_height_field)
    monkeypatch.setattr(bake, "_BAKE_POINTS", 1 << 30)
    old = [bake.bake_heights(scene, 32), *bake.bake_levels(scene, 32, 3), bake.bake_materials(scene, 32)]
    assert all(np.array_equal(a, b) for a, b in zip(new, old))
    monkeypatch.setattr(bake, "_BAKE_POINTS", 100)  # one row a batch, fewer elements near each
    assert all(np.array_equal(a, b) for a, b in zip(new, [bake.bake_heights(scene, 32), *bake.bake_levels(
        scene, 32, 3), bake.bake_materials(scene, 32)]))
