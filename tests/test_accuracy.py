"""Both renderers on the catalogue: parity on the groove-free plane, accuracy on every scene.

Each case writes its images and a record into the run's report (``--report-dir``), so a failure
links to real-time | reference | error | mismatch images of exactly that view. Center-mode cases
are also judged against their committed baselines (``baselines/<scene>.json``): a figure that
worsens beyond its regression tolerance fails, and so does a missing baseline.
``--update-baselines`` writes this run's figures as the new baselines instead. The figures and
their baselines go into the JUnit XML as properties (``--junitxml``).
"""

import pytest

from groovebench.baselines import FIGURES, baseline_settings
from groovebench.compare import Settings, check_record, compare_view, measure_frame_times, timing_size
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


def _compare(prepare, report_dir, record_result, name, view, light, settings=None, judge=None):
    """One comparison, its absolute bounds, and with ``judge`` (the ``baselines`` fixture's) its
    baseline; settings default to those the baselines are made with."""
    scene = catalogue_scene(name)
    cam = scene.view(view)
    lamp = scene.light(light)
    settings = settings or baseline_settings()
    prepared = prepare(scene)
    record = compare_view(scene, prepared, cam, lamp, settings, report_dir)
    record["failures"] = check_record(scene, record)
    if judge is not None:
        record["failures"] += judge(scene, record, lambda: measure_frame_times(prepared, cam, lamp, settings,
                                                                                  timing_size(scene, cam, lamp)))
    record["passed"] = not record["failures"]
    record_result(record)
    return scene, record


def _properties(record_property, record):
    """Figures, their baselines and limits as JUnit properties (CI tools chart these)."""
    compared = (record.get("baseline") or {}).get("figures") or {}
    for figure in FIGURES:
        record_property(figure, record.get(figure))
        if figure in compared:
            record_property(f"{figure}.baseline", compared[figure]["baseline"])
            record_property(f"{figure}.limit", compared[figure]["limit"])
    for key in ("frame_ms", "plain_frame_ms", "memory_kb", "gl_renderer", "mitsuba_variant"):
        record_property(key, record.get(key))
    record_property("baseline.status", (record.get("baseline") or {}).get("status"))


def _judge(baselines, request):
    return lambda scene, record, remeasure: baselines.judge(scene, record, request.node.nodeid, remeasure)


def _explain(record, report_dir):
    images = ", ".join(str(report_dir / p) for k, p in record["images"].items() if k.endswith("png"))
    return "\n".join(record["failures"]) + f"\nimages: {images}"


@pytest.mark.parametrize("name, view, light", PARITY)
def test_parity_on_the_groove_free_plane(gl, prepare, report_dir, record_result, baselines, request, record_property,
                                        name, view, light):
    """If this fails nothing else is trustworthy: the two sides disagree on conventions."""
    scene, record = _compare(prepare, report_dir, record_result, name, view, light, judge=_judge(baselines, request))
    _properties(record_property, record)
    assert record["facet_agreement"] == 1.0 and record["shadow_agreement"] == 1.0
    assert not record["failures"], _explain(record, report_dir)


@pytest.mark.parametrize("name, view, light", GROOVED)
def test_center_mode_accuracy(gl, prepare, report_dir, record_result, baselines, request, record_property,
                              name, view, light):
    """Absolute bounds (scenes/tolerances.py) and no regression against the committed baseline."""
    scene, record = _compare(prepare, report_dir, record_result, name, view, light, judge=_judge(baselines, request))
    _properties(record_property, record)
    assert record["within_validity"], "the catalogue's views must stay within the grid's maximum angle"
    assert not record["failures"], _explain(record, report_dir)


@pytest.mark.parametrize("name, view, light", PARITY + GROOVED)
def test_area_mode_against_its_baseline(gl, prepare, report_dir, record_result, baselines, request, record_property,
                                        name, view, light):
    """Pixel-area averages (Mitsuba's stratified samples against the shader's k x k grid): their
    gap depends on the sample counts, so only its regression against the baseline is judged."""
    from dataclasses import replace

    settings = replace(baseline_settings(), mode="area")
    scene, record = _compare(prepare, report_dir, record_result, name, view, light, settings,
                             judge=_judge(baselines, request))
    _properties(record_property, record)
    assert record["samples_reference"] == settings.spp and record["samples_realtime"] == settings.k ** 2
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
