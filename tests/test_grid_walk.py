"""``grooves:lists=walk``, paper 3.2's alternative to cell lists within a reach: cells list their
footprints' elements and every pass walks the grid along the ray. Its images must be the reach
lists' on every pixel the judge counts as valid (there, both see every element the rays can pass
over, and the CSG keys an element by its block, the tie rule's order, either way), on every
catalogue and paper scene (planes, spheres that wrap, the house's mesh of 17 x 3 tiles) and on a
tiled star whose grazing rays walk across the tiles' edges."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from groovebench.judge import judge_pixels
from realtime.groove_shader import GrooveShader, walk_cells
from realtime.packing import WALK_MARGIN, cell_blocks, pack_scene
from realtime.techniques import UnknownTechniqueError, create
from scenes import load_scene
from scenes.camera import base_points
from scenes.model import Camera, Groove, Path as GroovePath, Profile, classify_faces
from tests.conftest import ROOT, catalogue_paths, catalogue_scene

SCENES = catalogue_paths() + sorted((ROOT / "scenes" / "paper").glob("*.toml"))
FIELDS = ("radiance", "normal", "position", "lit", "groove", "hit")


def tiled_star():
    """star8 repeated 4 x 4 over its plane: its grooves run past the tile's edges, and the grazing
    view's rays cross several tiles' cells."""
    scene = catalogue_scene("star8")
    return dataclasses.replace(scene, name="star8_tiled", surface=dataclasses.replace(scene.surface, tiles=(4, 4)))


def tiled_joints():
    """Three long joints, nearly along u and v, over a plane of 3 x 3 tiles of 64 x 64 cells, seen
    close at a tile's edge and corner: rays walk from one tile's last cells into the next's
    first, where a joint and its periodic copies are listed in both."""
    scene = catalogue_scene("star8")
    grooves = (Groove("row", GroovePath(((-0.1, 0.5), (1.1, 0.512))), "lipped", "groove"),
               Groove("row_low", GroovePath(((-0.1, 0.02), (1.1, 0.03))), "v", "dark"),
               Groove("column", GroovePath(((0.3, -0.1), (0.31, 1.1))), "v", "red"),
               # stubs that start just inside a tile: no copy of them reaches the tile before, so
               # a ray walking in from there meets them only in the next period's cells
               Groove("stub_u", GroovePath(((0.012, 0.485), (0.4, 0.487))), "lipped", "red"),
               Groove("stub_v", GroovePath(((0.49, 0.012), (0.491, 0.35))), "lipped", "groove"))
    edge, corner, up = (-1 / 6, 0.0, 0.0), (-1 / 6, -1 / 6, 0.0), (0.0, 0.0, 1.0)
    views = (Camera("edge_oblique", (edge[0] + 0.05, -0.06, 0.08), edge, up, 12.0, (96, 72)),
             Camera("edge_grazing", (edge[0] + 0.10, -0.02, 0.04), edge, up, 10.0, (96, 72)),
             Camera("corner", (corner[0] + 0.04, corner[1] - 0.05, 0.07), corner, up, 14.0, (96, 72)),
             Camera("stub_end", (edge[0] - 0.08, -0.005, 0.03), (edge[0] + 0.002, -0.005, 0.0), up, 8.0, (96, 72)))
    return dataclasses.replace(scene, name="tiled_joints", grooves=grooves, views=views,
                               surface=dataclasses.replace(scene.surface, tiles=(3, 3)),
                               grid=dataclasses.replace(scene.grid, resolution=(64, 64)))


def deep_star():
    """Four of star8's grooves cut 40 thousandths deep (13 times the catalogue's) on a grid of
    512 x 512: the grazing view's valid rays walk more than 64 cells, past the steps the first
    pass can mark."""
    scene = catalogue_scene("star8")
    points = ((-0.006, 0.0), (-0.002, -0.04), (0.002, -0.04), (0.006, 0.0))
    deep = Profile("deep", points, classify_faces(points))
    return dataclasses.replace(scene, name="deep_star", profiles={**scene.profiles, "deep": deep},
                               grooves=tuple(dataclasses.replace(g, profile="deep") for g in scene.grooves[::2]),
                               grid=dataclasses.replace(scene.grid, resolution=(512, 512)))


def fine_grid(name: str, cells: int):
    """A catalogue scene on a grid of ``cells`` x ``cells``: cells far smaller than a ray's
    stretch through the band, so walks are many cells long and later passes skip most steps."""
    scene = catalogue_scene(name)
    return dataclasses.replace(scene, grid=dataclasses.replace(scene.grid, resolution=(cells, cells)))


#: Outputs that name a surface or a state: the walk must give the reach lists' exactly.
DISCRETE = ("lit", "groove", "hit")
#: Where a ray walks past the pattern's edge, the walk moves the ray by the whole periods it
#: crossed and evaluates the original element, where the reach lists hold a copy whose equations
#: were moved instead: the same surface, rounded apart by float32 (about 1e-8 of a groove unit).
ROUNDING = 1e-5


def differing_valid_pixels(scene, reach, walk, rounding: float = 0.0) -> tuple[int, int]:
    """(valid pixels, those of them whose outputs differ) over every view and light: any
    difference in ``DISCRETE``, in the others one over ``rounding`` relative."""
    judged_total = differ = 0
    for view in scene.views:
        base = base_points(scene.surface, view)
        for light in scene.lights:
            judged = judge_pixels(scene, view, light, base, reach.packed.cell_reach)
            valid = judged.mask & judged.valid
            a, b = reach.render(view, light), walk.render(view, light)
            same = np.ones(valid.shape, dtype=bool)
            for name in FIELDS:
                x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
                if name in DISCRETE:
                    equal = x == y
                else:
                    equal = (np.abs(x - y) <= rounding * np.maximum(np.abs(x), 1.0)) | (np.isnan(x) & np.isnan(y))
                same &= equal.all(axis=-1) if equal.ndim == 3 else equal
            judged_total += int(valid.sum())
            differ += int((valid & ~same).sum())
    return judged_total, differ


@pytest.mark.parametrize("path", SCENES, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_the_walk_renders_the_reach_lists_images(gl_context, path: Path):
    """Bit for bit where the pattern does not repeat (the same arithmetic on the same blocks);
    within float32 rounding where a ray may walk past a repeat (``ROUNDING``)."""
    scene = load_scene(path).with_resolution(64, 48)
    repeats = any(t > 1 or w for t, w in zip(scene.surface.tiles, scene.surface.wraps))
    reach = GrooveShader(gl_context).prepare(scene)
    walk = GrooveShader(gl_context, lists="walk").prepare(scene)
    judged, differ = differing_valid_pixels(scene, reach, walk, ROUNDING if repeats else 0.0)
    assert judged > 0
    assert differ == 0, f"{differ} of {judged} valid pixels differ"


@pytest.mark.parametrize("size", [(64, 48), (150, 100)])
@pytest.mark.parametrize("make", [tiled_star, tiled_joints])
def test_the_walk_crosses_tile_edges(gl_context, make, size):
    scene = make().with_resolution(*size)
    reach = GrooveShader(gl_context).prepare(scene)
    walk = GrooveShader(gl_context, lists="walk").prepare(scene)
    judged, differ = differing_valid_pixels(scene, reach, walk, ROUNDING)
    assert judged > 0.5 * size[0] * size[1] * len(scene.views) * len(scene.lights)
    assert differ == 0, f"{differ} of {judged} valid pixels differ"


@pytest.mark.parametrize("name, cells", [("star8", 256), ("deep_slot", 256), ("dense_cell", 128)])
def test_long_walks_and_their_later_passes(gl_context, name, cells):
    """Walks of many cells, whose later passes visit the steps the first marked: a later pass
    reading the mark of the step after its own changes 5,226-22,638 of these scenes' valid
    pixels at 96 x 72 (measured when this test was written)."""
    scene = fine_grid(name, cells).with_resolution(96, 72)
    reach = GrooveShader(gl_context).prepare(scene)
    walk = GrooveShader(gl_context, lists="walk").prepare(scene)
    assert walk.technique_facts.extras["max_cell_elements"] <= reach.technique_facts.extras["max_cell_elements"]
    judged, differ = differing_valid_pixels(scene, reach, walk)
    assert judged > 0.5 * 96 * 72 * len(scene.views) * len(scene.lights)
    assert differ == 0, f"{differ} of {judged} valid pixels differ"


def test_walks_longer_than_the_marks(gl_context):
    """Steps past the 64 the first pass can mark are visited on every pass: reading a mark for
    them instead changes 4,074 of deep_star's 41,472 valid pixels at 96 x 72 (measured when this
    test was written)."""
    scene = deep_star().with_resolution(96, 72)
    reach = GrooveShader(gl_context).prepare(scene)
    walk = GrooveShader(gl_context, lists="walk").prepare(scene)
    assert walk_cells(walk.packed, scene) > 64
    judged, differ = differing_valid_pixels(scene, reach, walk)
    assert judged > 0.5 * 96 * 72 * len(scene.views) * len(scene.lights)
    assert differ == 0, f"{differ} of {judged} valid pixels differ"


def test_a_walk_cut_short_is_seen(gl_context):
    """The comparison can fail: a walk of one cell (the base point's alone, as if the lists
    had no reach) changes valid pixels of the house, whose 17 x 3 tiles make its cells small."""
    scene = load_scene(ROOT / "scenes" / "paper" / "fig11_house.toml").with_resolution(64, 48)
    reach = GrooveShader(gl_context).prepare(scene)
    walk = GrooveShader(gl_context, {"MAX_WALK_CELLS": 1}, lists="walk").prepare(scene)
    judged, differ = differing_valid_pixels(scene, reach, walk)
    assert differ > 10, f"{differ} of {judged}"


def test_walk_lists_are_footprints_within_the_reach_lists():
    scene = catalogue_scene("star8")
    reach, walk = pack_scene(scene), pack_scene(scene, list_reach=WALK_MARGIN)
    nu, nv = scene.grid.resolution
    shorter = 0
    for iv in range(nv):
        for iu in range(nu):
            near, on = set(cell_blocks(reach, iu, iv)), set(cell_blocks(walk, iu, iv))
            assert on <= near, (iu, iv)
            shorter += len(on) < len(near)
    assert shorter > 0
    assert walk.memory_bytes < reach.memory_bytes
    # the walk's pixels are judged as the reach lists' are: by the cells' reach
    assert np.array_equal(walk.cell_reach, reach.cell_reach)


def test_an_unknown_list_kind_is_refused(gl_context):
    with pytest.raises(UnknownTechniqueError, match="technique 'grooves': parameter lists: expected one of its "
                                                    "choices, got 'diagonal'; known: reach, walk"):
        create("grooves", gl_context, lists="diagonal")


@pytest.mark.parametrize("list_reach, lists", [(None, "walk"), (WALK_MARGIN, "reach")])
def test_a_packing_of_the_other_kind_is_refused(gl_context, list_reach, lists):
    """A walk's grid words (WALK_NEAR) read as reach lists would decode as a list of 63 far out
    of range; reach lists walked would visit every element of a reach in every cell."""
    from realtime.groove_shader import PreparedGrooves
    from realtime.harness import Harness
    from realtime.packing import PackingError

    scene = catalogue_scene("star8").with_resolution(32, 24)
    with pytest.raises(PackingError, match=f"lists='{lists}' given a packing made with list_reach={list_reach!r}"):
        PreparedGrooves(Harness.for_context(gl_context), scene, None, pack_scene(scene, list_reach), lists=lists)
