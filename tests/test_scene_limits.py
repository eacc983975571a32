"""Scenes just under the old limits ran for minutes: a 1024 x 1024 grid listing 10,000 grooves in
every cell packed past 300 s, 199,988 tiled elements crashed manifold3d. The cell-entry count
(``cell_entry_bound``) bounds the packing's lists and is checked at load and before packing;
MAX_TILED_ELEMENTS is set from the CSG's measured cost (docs/scenes.md, "Limits")."""

from __future__ import annotations

import time

import numpy as np
import pytest

from realtime.packing import PackingError, pack_scene
from scenes import limits
from scenes.geometry import cell_entry_bound, cell_reach, footprint_corners, groove_elements
from scenes.loader import SceneError, scene_from_dict
from tests.conftest import CATALOGUE

import tomllib


def _v_groove(**changes) -> dict:
    data = tomllib.loads((CATALOGUE / "v_groove.toml").read_text())
    data.update(changes)
    return data


def _grooves(paths) -> list[dict]:
    return [{"name": f"g{i}", "profile": "v", "material": "groove", "path": [list(map(float, p)) for p in path]}
            for i, path in enumerate(paths)]


def _quads(scene) -> np.ndarray:
    return np.array([footprint_corners(e) for e in groove_elements(scene)]).reshape(-1, 4, 2)


@pytest.mark.parametrize("seed", range(6))
def test_the_widened_pre_count_bounds_what_the_packing_lists(seed):
    """On random scenes (tiled or not, random grids and paths) the count from the footprints'
    boxes is at least the cells' lists summed, and the footprints alone at most that count."""
    rng = np.random.default_rng(seed)
    tiles = [int(x) for x in rng.integers(1, 4, 2)]
    side = [int(x) for x in rng.integers(8, 48, 2)]
    paths = [rng.uniform(0.05, 0.95, (2, 2)) for _ in range(int(rng.integers(1, 8)))]  # may cross each other
    data = _v_groove(grooves=_grooves(paths), grid={"resolution": side, "max_angle_deg": 60.0})
    data["surface"]["tiles"] = tiles
    try:
        scene = scene_from_dict(data, "random.toml")
    except SceneError as exc:  # a random path may cross itself
        pytest.skip(str(exc))
    reaches = cell_reach(scene)
    widened = cell_entry_bound(scene, _quads(scene), reaches[..., 1:].max(axis=(0, 1)))
    try:
        listed = int(pack_scene(scene).cell_counts.sum())
    except PackingError as exc:  # more than 64 in a cell: count the lists themselves
        from realtime.packing import cell_lists
        from scenes.geometry import periodic_copies

        assert "within reach" in str(exc)
        listed = sum(len(c) for row in cell_lists(scene, periodic_copies(scene, groove_elements(scene)), reaches)
                     for c in row)
    assert cell_entry_bound(scene, _quads(scene)) <= widened
    assert listed <= widened
    assert listed > 0


def test_a_grid_of_thousands_of_grooves_in_every_cell_is_refused_at_load_in_seconds():
    """The audit's scene (1024 x 1024 cells, every one listing 10,000 grooves) is now over
    MAX_TILED_ELEMENTS too; 4,000 grooves each as wide as the plane still give 4 x 10^9 pairs."""
    data = _v_groove(grooves=_grooves([(-0.1, (i + 0.5) / 4_000), (1.1, (i + 0.5) / 4_000)] for i in range(4_000)),
                     grid={"resolution": [1024, 1024], "max_angle_deg": 85.0})
    data["profiles"]["v"]["points"] = [[-0.5, 0.0], [0.0, -0.003], [0.5, 0.0]]
    start = time.perf_counter()
    with pytest.raises(SceneError) as info:
        scene_from_dict(data, "audit.toml")
    assert time.perf_counter() - start < 30.0
    assert info.value.field == "grid.resolution"
    assert f"(MAX_CELL_ENTRIES = {limits.MAX_CELL_ENTRIES:,}:" in info.value.problem


def test_just_over_the_cell_entries_is_refused_at_load_and_just_inside_is_not():
    """Four grooves as wide as the plane on an N x 1024 grid cover every cell: 4 x 1024 N pairs."""
    def load(side_u):
        data = _v_groove(grooves=_grooves([(-a, 0.5), (1 + a, 0.5)] for a in (0.1, 0.2, 0.3, 0.4)),
                         grid={"resolution": [side_u, 1024], "max_angle_deg": 85.0})
        data["profiles"]["v"]["points"] = [[-0.5, 0.0], [0.0, -0.003], [0.5, 0.0]]
        return scene_from_dict(data, "wide.toml")

    side = limits.MAX_CELL_ENTRIES // (4 * 1024)
    inside = load(side)
    assert cell_entry_bound(inside, _quads(inside)) == 4 * 1024 * side <= limits.MAX_CELL_ENTRIES
    with pytest.raises(SceneError) as info:
        load(side + 1)
    assert info.value.field == "grid.resolution"
    assert f"cover {4 * 1024 * (side + 1):,} grid cells in all" in info.value.problem


def test_the_packing_counts_with_the_reach_before_it_lists_anything(monkeypatch):
    """Within the load's count, over it once the reach is added: refused before any list."""
    import realtime.packing as packing

    data = _v_groove(grid={"resolution": [1024, 1024], "max_angle_deg": 85.0})
    scene = scene_from_dict(data, "reach.toml")
    at_load = cell_entry_bound(scene, _quads(scene))
    widened = cell_entry_bound(scene, _quads(scene), cell_reach(scene)[..., 1:].max(axis=(0, 1)))
    assert at_load < widened
    monkeypatch.setattr(packing, "MAX_CELL_ENTRIES", (at_load + widened) // 2)

    def must_not_run(*args):
        raise AssertionError("cell_lists ran before the count")

    monkeypatch.setattr(packing, "cell_lists", must_not_run)
    with pytest.raises(PackingError, match=r"^reach\.toml: grid: the grooves' footprints widened by the cells' reach"):
        pack_scene(scene)


def test_tiled_elements_just_over_the_limit_are_refused_and_the_house_is_inside():
    """20 segments tiled n x n: 20 (n + 2)^2 elements; the limit stays under the measured 20,480
    (past 128 s at 5.3 GB; 9,680 took 115 s and 2.6 GB) and at or above 10,000 random scratches
    and the house's 3,800."""
    assert 10_000 <= limits.MAX_TILED_ELEMENTS < 20_480
    zigzag = [(-0.05 + 1.1 * k / 20, 0.5 + (0.1 if k % 2 else -0.1)) for k in range(21)]

    def load(n):
        data = _v_groove(grooves=_grooves([zigzag]))
        data["surface"]["tiles"] = [n, n]
        return scene_from_dict(data, "tiled.toml")

    n = max(k for k in range(1, 40) if 20 * (k + 2) ** 2 <= limits.MAX_TILED_ELEMENTS)
    assert load(n).surface.tiles == (n, n)
    with pytest.raises(SceneError) as info:
        load(n + 1)
    assert info.value.field == "surface.tiles"
    assert f"(MAX_TILED_ELEMENTS = {limits.MAX_TILED_ELEMENTS:,})" in info.value.problem
