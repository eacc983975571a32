"""The mesh speed study (groovebench/studies/mesh_speed.py), run small: what its records hold."""

import json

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
