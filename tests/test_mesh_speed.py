"""The mesh speed study (groovebench/studies/mesh_speed.py), run small: what its records hold."""

import json

import pytest

from groovebench.studies.mesh_speed import TECHNIQUES, run_mesh_speed


def test_the_study_times_each_technique_and_reports_the_csg_build_apart(gl, tmp_path):
    page = run_mesh_speed(tmp_path, frames=2, warmup=0, size=(32, 32), shadow_map=64, csg_budget_s=300.0,
                          totals=(10,), progress=lambda line: None)
    result = json.loads((tmp_path / "mesh_speed.json").read_text())
    rows = {r["technique"]: r for r in result["rows"]}
    assert set(rows) == set(TECHNIQUES) and page.exists() and (tmp_path / "mesh_speed.html").exists()
    for r in rows.values():
        assert r["grooves"] == 10 and r["frame_ms"] > 0 and r["plain_frame_ms"] > 0 and r["memory_bytes"] >= 0
        assert (r["width"], r["height"]) == (32, 32)
    mesh = rows["mesh"]
    assert mesh["csg_build_s"] > 0 and mesh["triangles"] > 0 and mesh["shadow_map"] == 64
    assert mesh["memory_bytes"] >= mesh["vertices"] * 12 + mesh["triangles"] * 12 + 64 * 64 * 4
    assert rows["grooves"]["csg_build_s"] is None
    # both passes of the paper's shader and every peer, on the same scene
    assert {"grooves[pass=compute]", "normal_map", "pom", "relief"} <= set(rows)
    assert "| 10 | mesh |" in page.read_text()
    assert (tmp_path / "mesh_speed.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_past_the_csg_budget_larger_meshes_are_not_built(gl, tmp_path):
    run_mesh_speed(tmp_path, frames=1, warmup=0, size=(16, 16), shadow_map=16, csg_budget_s=1e-9,
                   totals=(10, 100), progress=lambda line: None)
    rows = json.loads((tmp_path / "mesh_speed.json").read_text())["rows"]
    skipped = [r for r in rows if r["grooves"] == 100 and r["technique"] == "mesh"]
    assert len(skipped) == 1 and "frame_ms" not in skipped[0] and "budget" in skipped[0]["note"]
    assert any(r["grooves"] == 100 and r["technique"] == "grooves" and r["frame_ms"] > 0 for r in rows)


def test_a_stopped_study_keeps_every_measurement_it_made_and_says_it_is_incomplete(tmp_path, monkeypatch):
    # stopped in the third measurement (a long bake, say): the two before it are in the report,
    # which says it is incomplete (it was rewritten only after a whole scene, and said nothing)
    import groovebench.studies.mesh_speed as study

    calls = []

    def measure(scene, spec, params, frames, warmup):
        calls.append(spec.label)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return {"scene": scene.name, "grooves": len(scene.grooves), "technique": spec.label, "frame_ms": 1.0,
                "plain_frame_ms": 1.0, "overhead_ratio": 1.0, "memory_kb": 1.0, "prepare_s": 0.0,
                "csg_build_s": None, "triangles": None, "gl_renderer": "fake", "timing_method": "fake", "note": ""}

    monkeypatch.setattr(study, "measure", measure)
    with pytest.raises(KeyboardInterrupt):
        study.run_mesh_speed(tmp_path, frames=1, warmup=0, size=(16, 16), shadow_map=16, csg_budget_s=300.0,
                             totals=(10, 100), progress=lambda line: None)
    result = json.loads((tmp_path / "mesh_speed.json").read_text())
    assert [r["technique"] for r in result["rows"]] == list(TECHNIQUES[:2])
    total = 2 * len(TECHNIQUES)
    assert result["incomplete"] == f"incomplete: 2 of {total} measurements (interrupted by SIGINT (Ctrl-C))"
    assert f"**incomplete: 2 of {total} measurements" in (tmp_path / "mesh_speed.md").read_text()
    assert (tmp_path / "mesh_speed.png").is_file()
