"""Both renderers on the catalogue: parity on the groove-free plane, accuracy on every scene.

Each case writes its images and a record into the run's report (``--report-dir``), so a failure
links to real-time | reference | error | mismatch images of exactly that view.
"""

import pytest

from groovebench.compare import Settings, check_record, compare_view
from tests.conftest import catalogue_paths, catalogue_scene
from scenes import load_scene

CASES = [
    pytest.param(path.stem, view.name, light.name, id=f"{path.stem}-{view.name}-{light.name}")
    for path in catalogue_paths()
    for scene in [load_scene(path)]
    for view in scene.views
    for light in scene.lights
]
PARITY = [case for case in CASES if case.values[0] == "flat"]
GROOVED = [case for case in CASES if case.values[0] != "flat"]


def _compare(prepare, report_dir, record_result, name, view, light, settings=Settings(timing_frames=10)):
    scene = catalogue_scene(name)
    cam = next(v for v in scene.views if v.name == view)
    lamp = next(lt for lt in scene.lights if lt.name == light)
    record = compare_view(scene, prepare(scene), cam, lamp, settings, report_dir)
    record["failures"] = check_record(scene, record)
    record["passed"] = not record["failures"]
    record_result(record)
    return scene, record


def _explain(record, report_dir):
    images = ", ".join(str(report_dir / p) for k, p in record["images"].items() if k.endswith("png"))
    return "\n".join(record["failures"]) + f"\nimages: {images}"


@pytest.mark.parametrize("name, view, light", PARITY)
def test_parity_on_the_groove_free_plane(gl, prepare, report_dir, record_result, name, view, light):
    """If this fails nothing else is trustworthy: the two sides disagree on conventions."""
    scene, record = _compare(prepare, report_dir, record_result, name, view, light)
    assert record["facet_agreement"] == 1.0 and record["shadow_agreement"] == 1.0
    assert not record["failures"], _explain(record, report_dir)


@pytest.mark.parametrize("name, view, light", GROOVED)
def test_center_mode_accuracy(gl, prepare, report_dir, record_result, name, view, light):
    scene, record = _compare(prepare, report_dir, record_result, name, view, light)
    assert record["within_validity"], "the catalogue's views must stay within the grid's maximum angle"
    assert not record["failures"], _explain(record, report_dir)


# Each level: (reference samples per pixel, real-time k for k x k), coarse to fine.
AREA_LEVELS = [(4, 2), (16, 4), (64, 8)]


@pytest.mark.parametrize("name, view, light", [
    pytest.param("v_groove", "oblique", "low_sun", id="v_groove-oblique-low_sun"),
    pytest.param("lipped_scratch", "grazing", "key", id="lipped_scratch-grazing-key"),
])
def test_area_mode_gap_shrinks_as_sampling_grows(gl, prepare, report_dir, record_result, name, view, light):
    """Both sides converge to the same pixel-area average, so their gap must fall with N and k."""
    gaps = []
    for spp, k in AREA_LEVELS:
        settings = Settings(mode="area", size=(80, 60), spp=spp, k=k, timing_frames=3, timing_warmup=1)
        _, record = _compare(prepare, report_dir, record_result, name, view, light, settings)
        assert record["samples_reference"] == spp and record["samples_realtime"] == k * k
        gaps.append(record["rel_rmse"])
    assert gaps[0] > gaps[1] > gaps[2], f"rel_rmse per level {AREA_LEVELS}: {gaps}"
    assert gaps[2] < 0.5 * gaps[0], f"the gap fell only from {gaps[0]:.3g} to {gaps[2]:.3g}"
