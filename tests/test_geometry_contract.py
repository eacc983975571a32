"""Corners of the geometry contract, checked as properties of the elements both renderers read.

At an interior or closing vertex the two segments' caps are one line, the bisector (docs/geometry.md, "Elements, caps"):
it is the line on which a point has the same signed distance from both centre lines, so the two
cross-sections coincide there and H has no seam; and the two footprints neither overlap nor leave
a gap. Both renderers take caps from ``scenes.geometry``, so they agree with each other whatever
the caps are: only a property like this one sees a wrong miter.
"""

import numpy as np
import pytest

from scenes.geometry import element_footprint, groove_elements
from tests.conftest import catalogue_scene


def _corners(scene):
    elements = groove_elements(scene)
    by_groove = {}
    for e in elements:
        by_groove.setdefault(e.groove, []).append(e)
    for chain in by_groove.values():
        closed = not chain[0].start_is_free
        for k in range(len(chain) if closed else len(chain) - 1):
            yield chain[k], chain[(k + 1) % len(chain)]


@pytest.mark.parametrize("name", ["fig7_corner", "closed_square"])
def test_corner_footprints_meet_on_the_bisector(name):
    scene = catalogue_scene(name)
    corners = list(_corners(scene))
    assert corners, "the scene has no corner"
    rng = np.random.default_rng(5)
    for before, after in corners:
        vertex = np.asarray(before.end)
        assert np.allclose(vertex, after.start)
        half = max(-before.profile.d_min, before.profile.d_max)
        # points on the cap line of `before`, across the groove's width
        cap = np.asarray(before.cap_end[:2])
        along = np.array([-cap[1], cap[0]])
        on_cap = vertex + rng.uniform(-2 * half, 2 * half, 400)[:, None] * along
        d_before = on_cap @ before.line[:2] + before.line[2]
        d_after = on_cap @ after.line[:2] + after.line[2]
        np.testing.assert_allclose(d_before, d_after, atol=1e-12,
                                   err_msg="the cap is not where the two cross-sections coincide (not the bisector)")
        # near the vertex, inside the strip of either: exactly one footprint, no overlap, no gap
        pts = vertex + rng.uniform(-half, half, (4000, 2))
        _, in_before = element_footprint(before, pts)
        _, in_after = element_footprint(after, pts)
        d_b = pts @ before.line[:2] + before.line[2]
        d_a = pts @ after.line[:2] + after.line[2]
        within = ((d_b >= before.profile.d_min) & (d_b <= before.profile.d_max)
                  & (d_a >= after.profile.d_min) & (d_a <= after.profile.d_max))
        assert not (in_before & in_after).any(), "the two footprints overlap at the corner"
        assert (in_before | in_after)[within].all(), "the two footprints leave a gap at the corner"


def test_surface_groove_by_hand():
    """Two square grooves of equal depth crossing (a along v, index 0; b along u, index 1) and a
    flat-topped ridge (index 2) beside them: the shared floor is a's (lowest index), b's own floor
    b's, the base -1, the ridge's top the ridge's, and where a's subtraction cuts the ridge, a's."""
    from dataclasses import replace

    from scenes.geometry import surface_groove
    from scenes.model import Groove, Path

    ridge = catalogue_scene("protrude_dig_crossing").profiles["ridge"]
    scene = catalogue_scene("square_groove")
    scene = replace(scene, profiles={**scene.profiles, "ridge": ridge}, grooves=(
        Groove("a", Path(((0.5, 0.3), (0.5, 0.7))), "square", "groove"),
        Groove("b", Path(((0.3, 0.5), (0.7, 0.5))), "square", "groove"),
        Groove("ridge", Path(((0.3, 0.6), (0.7, 0.6))), "ridge", "groove")))
    points = {(0.5, 0.5): 0, (0.6, 0.5): 1, (0.6, 0.55): -1, (0.6, 0.6): 2, (0.5, 0.6): 0}
    got = surface_groove(scene, np.array(list(points)))
    assert got.tolist() == list(points.values())
