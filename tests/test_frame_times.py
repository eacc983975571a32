"""The test run's FPS report: the timing stage (groovebench.timing) on each catalogue scene's
speed case (its first view under its first light, timed at SPEED_SIZE), once per scene, apart
from the accuracy tests. Its figures join the accuracy record of the same case in the run's
report (the plugin merges records of ``stage`` "timing"), and are compared with the baseline's
ratios as a note, never a failure: speed is reported, not gated (a loaded machine alone moved
an unmodified shader's ratio to 1.56x its baseline)."""

import math

import pytest

from groovebench.baselines import DEFAULT_DIR, baseline_settings, judge
from groovebench.compare import compare_view
from groovebench.timing import SPEED_SIZE, TIMING_KEYS, time_records
from tests.conftest import catalogue_paths, catalogue_scene


@pytest.mark.parametrize("name", [p.stem for p in catalogue_paths()])
def test_the_speed_case_is_timed_once(prepare, report_dir, record_result, name):
    scene = catalogue_scene(name)
    view, light = scene.views[0], scene.lights[0]
    settings = baseline_settings()
    prepared = prepare(scene)
    record = compare_view(scene, prepared, view, light, settings, report_dir)
    assert record["speed_case"] and record["timing_size"] == "x".join(map(str, SPEED_SIZE))
    assert time_records(scene, {record["technique"]: prepared}, [record], settings) == 1
    for key in ("frame_ms", "plain_frame_ms", "overhead_ratio", "aov_frame_ms", "aov_overhead_ratio"):
        assert math.isfinite(record[key]) and record[key] > 0, key
    # one round at least (``timing_wall_s`` bounds the rest)
    assert record["timed_frames"] >= -(-settings.timing_frames // settings.timing_rounds)
    assert record["timing_light"] == light.name
    assert judge(scene, record, DEFAULT_DIR) == [], "speed never fails against a baseline; accuracy is test_accuracy's"
    record_result({**{k: record[k] for k in TIMING_KEYS}, "stage": "timing", "scene": record["scene"],
                   "view": record["view"], "light": record["light"], "mode": record["mode"],
                   "technique": record["technique"], "baseline_speed": record["baseline"]["figures"].get(
                       "overhead_ratio"), "speed_notes": record["baseline"]["notes"]})
