"""The grid walk's counts (groovebench/studies/cell_walk.py): the cells a segment crosses on
hand-made grids, the footprint packing against the reach packing, and the walk's eye segment
against the elements the shader's first pass marks as met."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from groovebench.studies.cell_walk import cells_crossed, footprint_scene, walk_counts, walk_work
from groovebench.studies.costs import star_scene
from groovebench.studies.time_profile import count_work, prepare_stages
from realtime.packing import cell_blocks, pack_scene
from tests.conftest import catalogue_scene


def _grid_scene(res: tuple[int, int]):
    scene = star_scene(1, (8, 8))
    return dataclasses.replace(scene, grid=dataclasses.replace(scene.grid, resolution=res))


def test_cells_crossed_sums_each_cell_once():
    scene = _grid_scene((4, 4))
    counts = np.arange(16).reshape(4, 4)  # [iv, iu]: cell (iu, iv) holds 4 iv + iu
    start = np.array([[0.30, 0.60],    # inside cell (1, 2): 9
                      [0.05, 0.10],    # along u through cells (0..2, 0): 0 + 1 + 2
                      [0.90, 0.90],    # across the pattern's corner: (3, 3), then (0, 0) wrapped
                      [0.10, 0.10]])   # back and forth over one cell: 0, however long
    move = np.array([[0.1, 0.05], [0.6, 0.0], [0.2, 0.2], [0.0, 0.0]])
    assert cells_crossed(scene, start, move, counts).tolist() == [9, 3, 15, 0]


def test_footprint_lists_are_within_the_reach_lists():
    scene = catalogue_scene("star8")
    reach, walk = pack_scene(scene), pack_scene(footprint_scene(scene))
    nu, nv = scene.grid.resolution
    fewer = 0
    for iv in range(nv):
        for iu in range(nu):
            near, on = set(cell_blocks(reach, iu, iv)), set(cell_blocks(walk, iu, iv))
            assert on <= near, (iu, iv)
            fewer += len(on) < len(near)
    assert fewer > 0  # the reach reaches beyond the footprints somewhere
    assert walk.memory_bytes <= reach.memory_bytes


@pytest.mark.parametrize("name, view_name", [("deep_slot", "steep"), ("deep_slot", "oblique"), ("star8", "grazing")])
def test_the_walk_crosses_every_element_the_eye_ray_meets(gl_context, name, view_name):
    """Every element the shader's first pass marks as met (its stretch through the height band
    passes over the footprint) is listed in a cell the walk's eye segment crosses: per pixel, the
    elements met are at most the walk's count. On a grid of 256 x 256, finer than the stretch,
    a segment pointing the wrong way misses 1,632 of deep_slot steep's 3,552 pixels that meet one."""
    scene = catalogue_scene(name).with_resolution(96, 64)
    scene = dataclasses.replace(scene, grid=dataclasses.replace(scene.grid, resolution=(256, 256)))
    view = next(v for v in scene.views if v.name == view_name)
    light = scene.lights[0]
    programs = prepare_stages(scene, gl_context)
    counted = count_work(programs["count"], view, light)
    walk = walk_counts(scene, view, light, programs["full"].packed, pack_scene(footprint_scene(scene)))
    judged = walk["seen"] & counted["hit"]
    meets = judged & (counted["elements_met"] > 0)
    assert meets.sum() > 1000
    missed = judged & (counted["elements_met"] > walk["walk_high_eye"])
    assert not missed.any(), f"{int(missed.sum())} pixels meet an element the walk does not cross"


def test_walk_work_on_a_dense_scene():
    """random scratches in cells of about 2 mm with a reach of about 6: the footprint lists are
    shorter than the reach lists and so is the walk's first pass across the band, in the mean."""
    from groovebench.studies.costs import random_scene

    scene = random_scene(1000, 0, (64, 48))
    work = walk_work(scene, scene.views[0], scene.lights[0])
    assert work["pixels"] == 64 * 48
    assert work["walk_kb"] < work["reach_kb"]
    assert work["walk_max_cell"] < work["reach_max_cell"]
    assert work["walk_high"]["mean"] < work["reach"]["mean"]
