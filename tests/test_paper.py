"""The paper's reproduction: its scene files, Table 1's arithmetic, and ``groovebench reproduce``
run end to end at a reduced size (issue 5's CI check)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from groovebench.studies.paper import TABLE1, paper_arithmetic, texture_kb
from groovebench.studies.reproduce import ReproduceError, paper_scene_files, run_reproduce, table1
from scenes import load_scene
from scenes.paper import generate


def test_committed_scene_files_are_what_the_generator_writes(capsys):
    assert generate.main(["--check"]) == 0, capsys.readouterr().out


@pytest.mark.parametrize("row", TABLE1, ids=lambda r: r.figure.replace(" ", "_"))
def test_every_table1_row_has_its_scene_and_grid(row):
    scene = load_scene(generate.HERE / f"{row.scene}.toml")
    assert row.view in [v.name for v in scene.views]
    assert scene.grid.resolution == row.grid


def test_texture_kb_is_four_bytes_a_cell_and_sixteen_a_texel():
    assert texture_kb((60, 60), (61, 61)) == (3600 * 4 + 3721 * 16) / 1024


@pytest.mark.parametrize("figure, fits", [("8 top left", True), ("8 top middle", True), ("8 bottom right", True),
                                          ("10 bottom left", True), ("11 top left", True),
                                          ("9 bottom left", False), ("10 bottom right", False)])
def test_paper_arithmetic(figure, fits):
    """60x60 / 61x61 gives the printed 72 KB; the 25x25 / 16x16 rows print 8 KB where the formula
    gives 6.4, which a grid padded to 32x32 explains exactly (8.0)."""
    row = next(r for r in TABLE1 if r.figure == figure)
    result = paper_arithmetic(row)
    assert result["fits"] is fits
    if not fits:
        assert result["formula_kb"] == pytest.approx(6.44, abs=0.01)
        assert "32x32 / 16x16 gives 8.0 KB" in result["explained_by"]


def test_only_that_matches_nothing_names_the_scenes():
    with pytest.raises(ReproduceError, match="matches no scene.*fig08_top_left"):
        paper_scene_files("fig99*")


def test_table1_without_a_rows_scene_is_an_error():
    with pytest.raises(ReproduceError, match="8 top left.*fig08_top_left"):
        table1([], {}, complete=True)


def test_a_gpu_table_without_rows_is_an_error(tmp_path):
    bad = tmp_path / "table1.json"
    bad.write_text(json.dumps({"date": "x"}))
    with pytest.raises(ReproduceError, match=r"table1.json: rows: expected a list"):
        run_reproduce(tmp_path / "out", only="fig09_bottom_left", gpu_table=bad)
    assert not (tmp_path / "out" / "table1.json").exists()


@pytest.fixture(scope="module")
def reproduction(report_dir, gl_context):
    """The whole reproduction at 96 x 72, written into the test report (paper/) so that its
    montages, table and every panel's comparison are in the run's HTML report."""
    out = report_dir / "paper"
    lines = []
    result = run_reproduce(out, size=(96, 72), fps_size=(96, 72), frames=2, warmup=1, command="test",
                           progress=lines.append)
    return out, result, lines


def test_reproduce_writes_every_table1_row(reproduction):
    out, result, lines = reproduction
    data = json.loads((out / "table1.json").read_text())
    assert [r["figure"] for r in data["rows"]] == [r.figure for r in TABLE1]
    for row in data["rows"]:
        assert row["fps_here"] > 0 and row["memory_kb"] > 0 and row["renderer"], row
        # which program each FPS timed: the deployed one (sRGB8, no AOVs), and the AOV one beside it
        assert row["frame_timing"] == "deployed" and row["aov_fps_here"] > 0
        assert row["fps_here"] == pytest.approx(1000.0 / row["frame_ms_here"])
        assert row["aov_fps_here"] == pytest.approx(1000.0 / row["aov_frame_ms_here"])
        assert row["fps_gpu"] is None  # no GPU table given: "not measured", never a guess
        assert row["grid"] == row["paper_grid"]
        # the paper's one-texel blocks can only shrink ours (by 2 texels a block), never below the grid
        assert row["paper_formula_kb"] > 0
        grid_kb = np.prod([int(n) for n in row["grid"].split("x")]) * 4 / 1024
        assert grid_kb < row["memory_kb_one_texel_blocks"] < row["memory_kb"]
    markdown = (out / "table1.md").read_text()
    for r in TABLE1:
        assert f"| {r.figure} |" in markdown
    assert "not measured" in markdown
    assert "| FPS here, deployed (size) | FPS here, AOV | FPS GPU (timing, size) |" in markdown
    # the run finished: its partial tables, written after every scene, are gone, and it says none
    assert data["scenes_done"] == data["scenes"] == len(paper_scene_files()) and "partial" not in markdown
    assert not list(out.glob("*.partial.*"))
    assert len(lines) == len(result["records"])  # one progress line per panel
    assert all("FPS deployed" in line for line in lines)
    # timed at --fps-size by reproduce itself; the records' own timing fields say not timed
    assert all(r["fps_frame_timing"] == "deployed" and r["frame_timing"] is None for r in result["records"])


def test_reproduce_writes_a_montage_per_figure(reproduction):
    from PIL import Image

    out, result, _ = reproduction
    figures = sorted({r["figure"] for r in result["records"]})
    assert figures == ["fig08", "fig09", "fig10", "fig11"]
    for figure in figures:
        image = np.asarray(Image.open(out / f"{figure}.png").convert("L"))
        panels = sum(r["figure"] == figure for r in result["records"])
        assert image.shape[0] >= panels * 72 and image.shape[1] >= 4 * 96
        assert image.std() > 10  # pictures, not a blank canvas


def test_every_figure_meets_the_geometry_thresholds(reproduction, record_result):
    _, result, _ = reproduction
    for record in result["records"]:
        record_result({**record, "images": {k: f"paper/compare/{v}" for k, v in record["images"].items()}})
    failures = {f"{r['scene']}/{r['view']}": r["failures"] for r in result["records"] if not r["passed"]}
    assert not failures


def test_one_texel_blocks_take_two_texels_off_each_block():
    """Blocks are stored once (realtime/packing.py), so the caps cost two texels a block, not a cell
    entry; the grid texture counts with its list rows (10 x 20 cells, 5 rows of lists)."""
    from groovebench.studies.reproduce import one_texel_block_kb

    record = {"grid_res": "10x20", "grid_texture_res": "10x25", "texels_used": 500, "cell_entries": 1000, "blocks": 100}
    assert one_texel_block_kb(record) == (10 * 25 * 4 + (500 - 2 * 100) * 16) / 1024


@pytest.mark.parametrize("bad, field", [(["not a row"], r"rows\[0\]: expected an object"),
                                        ([{"figure": "8 top left", "fps_here": "fast", "renderer": "x",
                                           "fps_size": "1x1"}], r"rows\[0\].fps_here: expected a positive number")])
def test_a_gpu_table_with_a_bad_row_is_an_error(tmp_path, bad, field):
    path = tmp_path / "table1.json"
    path.write_text(json.dumps({"rows": bad}))
    with pytest.raises(ReproduceError, match=field):
        run_reproduce(tmp_path / "out", only="fig09_bottom_left", gpu_table=path)


def test_the_house_is_judged_on_most_of_its_walls():
    """The interior margin is a groove's reach in groove units (uv times the tiles): read as uv it
    would leave half of each wall out on a chart tiled 17 x 3."""
    from scenes.camera import base_points, interior_mask

    scene = load_scene(generate.HERE / "fig11_house.toml")
    for view in scene.views:
        _, hit = base_points(scene.surface, view)
        assert interior_mask(scene.surface, view, 0.0567).sum() >= 0.85 * hit.sum(), view.name


@pytest.mark.parametrize("scales", ["1", "1,1", "1,0", "1,-0.5", "1,x"])
def test_sweep_rejects_scales_that_cannot_give_a_slope(scales, capsys):
    from groovebench.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["sweep", str(generate.HERE / "fig10_top.toml"), "--scales", scales])
    assert exc.value.code == 2 and "--scales" in capsys.readouterr().err


def test_a_gpu_tables_missed_bounds_come_with_its_fps(tmp_path):
    from groovebench.studies.reproduce import _read_gpu_table

    path = tmp_path / "table1.json"
    path.write_text(json.dumps({"date": "d", "rows": [
        {"figure": "11 top left", "fps_here": 54.2, "renderer": "GPU", "fps_size": "1920x1080",
         "failures": ["height_agreement = 0.95, must be >= 0.999 (reason)"]}]}))
    # a table from before frame_timing timed the AOV program, the only one there was
    assert _read_gpu_table(path)["11 top left"] == {"fps": 54.2, "frame_timing": "aov", "renderer": "GPU",
                                                    "fps_size": "1920x1080", "date": "d", "missed": ["height_agreement"]}


def test_a_gpu_tables_fps_name_their_frame_timing(tmp_path):
    from groovebench.studies.reproduce import _read_gpu_table, table1_markdown

    path = tmp_path / "table1.json"
    row = {"figure": "8 top left", "fps_here": 900.0, "renderer": "GPU", "fps_size": "1920x1080"}
    path.write_text(json.dumps({"rows": [{**row, "frame_timing": "deployed"}]}))
    assert _read_gpu_table(path)["8 top left"]["frame_timing"] == "deployed"
    path.write_text(json.dumps({"rows": [{**row, "frame_timing": "quick"}]}))
    with pytest.raises(ReproduceError, match=r"rows\[0\].frame_timing: expected one of deployed, aov"):
        _read_gpu_table(path)
    ours = {"figure": "8 top left", "paper_fps": 895.5, "paper_memory_kb": 72, "paper_grid": "60x60",
            "paper_data": "61x61", "paper_formula_kb": 72.1, "paper_formula_fits": True, "paper_formula_note": None,
            "grid": "60x60", "data": "64x64", "memory_kb": 80.0, "memory_kb_one_texel_blocks": 70.0,
            "fps_here": 50.0, "aov_fps_here": 40.0, "fps_size": "96x72", "fps_gpu": 900.0,
            "gpu_frame_timing": "deployed", "gpu_fps_size": "1920x1080", "gpu_renderer": "GPU", "gpu_date": "d",
            "gpu_missed_bounds": None, "renderer": "llvmpipe", "facet_agreement": 1.0, "shadow_agreement": 1.0,
            "rel_rmse": 1e-3, "passed": True, "failures": []}
    markdown = table1_markdown({"rows": [ours], "figures": [], "notes": []})
    assert "| 50.0 (96x72) | 40.0 | 900.0 (deployed, 1920x1080) |" in markdown


class _Stopped(Exception):
    pass


def test_a_run_stopped_after_a_scene_keeps_its_rows_beside_the_last_complete_table(tmp_path, gl_context):
    out = tmp_path / "paper"
    out.mkdir()
    (out / "table1.json").write_text('{"rows": []}')  # an earlier complete run's, to be kept

    def stop_at_the_second_scene(line: str) -> None:
        if "fig09_bottom_right" in line:
            raise _Stopped(line)

    with pytest.raises(_Stopped):
        run_reproduce(out, only="fig09_*", size=(32, 24), fps_size=(32, 24), frames=1, warmup=0,
                      progress=stop_at_the_second_scene)
    assert (out / "table1.json").read_text() == '{"rows": []}'
    partial = json.loads((out / "table1.partial.json").read_text())
    assert [r["figure"] for r in partial["rows"]] == ["9 bottom left"]
    assert partial["scenes_done"] == 1 and partial["scenes"] == 2
    assert "**partial: 1 of 2 scenes**" in (out / "table1.partial.md").read_text()
