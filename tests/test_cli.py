"""The command line under hostile input: exit status 0 / 1 / 2 / 3, bad options and scene files
refused before anything is written (the output folder is snapshotted before and after), outputs
that never leave their folder, and a crash that keeps the previous report and says where it
happened. Every run is a subprocess of ``python -m groovebench`` on this tree."""

import hashlib
import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from reports.results import read_results

from tests.conftest import ROOT

# The runs time frames, which takes the machine-wide CPU lock exclusively: a test holding it
# shared would block its own subprocess.
pytestmark = pytest.mark.cpu_lock_free

#: One V groove, one view, two lights (two comparisons), 32 x 24 pixels: a run takes seconds.
TINY = """
name = "{name}"
description = "a tiny scene for the command-line tests"

[surface]
type = "plane"
size = [1.0, 1.0]
height_scale = 1.0
material = "base"

[grid]
resolution = [16, 16]
max_angle_deg = 85

[render]
resolution = [32, 24]

[materials.base]
albedo = [0.55, 0.5, 0.45]
specular = [0.3, 0.3, 0.3]
roughness = 0.35

[materials.groove]
albedo = [0.25, 0.3, 0.6]
specular = [0.5, 0.5, 0.5]
roughness = 0.2

[profiles.v]
points = [[-0.004, 0.0], [0.0, -0.003], [0.004, 0.0]]

[[grooves]]
name = "v"
profile = "v"
material = "groove"
path = [[-0.1, 0.5], [1.1, 0.5]]

[[views]]
name = "{view}"
position = [0.05, -0.12, 0.18]
target = [0.0, 0.0, 0.0]
fov_deg = 30

[[lights]]
name = "key"
type = "point"
position = [0.08, -0.05, 0.25]
intensity = [0.4, 0.38, 0.35]

[[lights]]
name = "low_sun"
type = "directional"
direction = [0.3, 0.8, -0.5]
irradiance = [2.0, 2.0, 2.0]
"""


def tiny(folder: Path, file: str = "tiny.toml", name: str = "tiny", view: str = "oblique") -> Path:
    path = folder / file
    path.write_text(TINY.format(name=name.replace("\\", "\\\\"), view=view))
    return path


#: Fails a run at the n-th reference render (argv[1]), inside reference.render, then runs the CLI
#: on the rest of argv: an internal error where a defect in the reference would be.
CRASH = """
import sys
import reference.render as render
count, real = [0], render.pixel_rays
def pixel_rays(view):
    count[0] += 1
    if count[0] == int(sys.argv[1]):
        raise ZeroDivisionError("injected for the test")
    return real(view)
render.pixel_rays = pixel_rays
from groovebench.cli import main
sys.exit(main(sys.argv[2:]))
"""


def groovebench(*args, crash_at: int | None = None, wrap=(), timeout=300):
    """``python -m groovebench ARGS`` on this tree (``crash_at``: through ``CRASH``; ``wrap``: a
    command line that runs it)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "GROOVEBENCH_CACHE": "off"}
    cmd = [sys.executable, "-m", "groovebench"] if crash_at is None else [sys.executable, "-c", CRASH, str(crash_at)]
    return subprocess.run([*map(str, wrap), *cmd, *map(str, args)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout)


def snapshot(folder: Path) -> dict[str, str]:
    """Every path under ``folder`` (itself included) with its kind and content hash."""
    out = {}
    for path in [folder, *sorted(folder.rglob("*"))] if folder.exists() else []:
        rel = str(path.relative_to(folder))
        out[rel] = "dir" if path.is_dir() else hashlib.sha256(path.read_bytes()).hexdigest()
    return out


@pytest.fixture
def workspace(tmp_path):
    """A scene file, and an output folder holding an earlier run's report, under ``tmp_path``."""
    scene = tiny(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "index.html").write_text("<p>an earlier report</p>")
    (out / "results.json").write_text("[]\n")
    return scene, out


def assert_refused(proc, *fragments):
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("groovebench: ")]
    assert len(lines) == 1, proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


# --------------------------------------------------------------------------- options

BAD_OPTIONS = [
    (["compare", "{scene}", "--spp", "16"], "option --spp: applies to --mode area only"),
    (["compare", "{scene}", "--k", "2"], "option --k: applies to --mode area only"),
    (["compare", "{scene}", "--size", " 32 x 24 "], "option --size: expected WIDTHxHEIGHT"),
    (["compare", "{scene}", "--size", "\uff13\uff12x24"], "option --size: expected WIDTHxHEIGHT"),  # fullwidth 32
    (["compare", "{scene}", "--size", "\u0663\u0662x\u0662\u0664"], "option --size: expected WIDTHxHEIGHT"),  # Arabic-Indic
    (["compare", "{scene}", "--size", "100000x100000"], "MAX_IMAGE_SIDE"),
    (["compare", "{scene}", "--size", "20000x1"], "MAX_IMAGE_SIDE"),
    (["compare", "{scene}", "--size", "1x1"], "MIN_IMAGE_SIDE"),
    (["compare", "{scene}", "--size", "4000x4000"], "MAX_IMAGE_PIXELS"),
    (["compare", "{scene}", "--mode", "area", "--spp", "15"], "option --spp: must be a square number"),
    (["compare", "{scene}", "--frames", "\u0665"], "option --frames: expected an integer"),
    (["costs", "--csg-budget", "nan"], "option --csg-budget"),
    (["costs", "--csg-budget", "inf"], "option --csg-budget"),
    (["costs", "--csg-budget", "0"], "option --csg-budget: must be a finite number above 0"),
    (["costs", "--csg-budget", "5", "--no-csg"], "option --no-csg: not allowed with option --csg-budget"),
    (["bench", "{scene}", "--no-reference", "--spp", "4"], "option --spp: sets the reference's samples"),
    (["sweep", "{scene}"], "surface.type: a sweep of depth / radius needs a sphere or a cylinder"),
    (["sweep", str(ROOT / "scenes" / "paper" / "fig10_top.toml"), "--view", "nope"], "option --view: scene"),
    (["sweep", str(ROOT / "scenes" / "paper" / "fig10_top.toml"), "--scales", "1,inf"], "option --scales"),
    (["meshspeed", "--shadow-map", "0"], "option --shadow-map: must be at least 1"),
    (["meshspeed", "--shadow-map", "16385"], "option --shadow-map: must be at most 16384"),  # MAX_SHADOW_MAP
    (["meshspeed", "--csg-budget", "0"], "option --csg-budget: must be a finite number above 0"),
    (["reproduce", "--only", "no-such-figure*"], "--only 'no-such-figure*' matches no scene"),
    (["reproduce", "--gpu-table", "{missing}"], "cannot read a table1.json"),
]


@pytest.mark.parametrize("args, message", BAD_OPTIONS, ids=[" ".join(a[0:1] + a[2:]) for a, _ in BAD_OPTIONS])
def test_a_bad_option_exits_2_and_creates_or_deletes_nothing(workspace, args, message):
    scene, out = workspace
    before = snapshot(out.parent)
    args = [a.format(scene=scene, missing=out.parent / "missing.json") for a in args]
    proc = groovebench(*args, "--out", out)
    assert_refused(proc, message)
    assert snapshot(out.parent) == before


@pytest.mark.parametrize("out", ["", "{file}", "{file}/sub", "/proc", "/proc/groovebench-test", "/sys/groovebench-test"])
def test_an_out_that_is_no_writable_folder_exits_2(workspace, out):
    scene, folder = workspace
    file = folder.parent / "a-file"
    file.write_text("keep me\n")
    before = snapshot(folder.parent)
    out = out.format(file=file)
    proc = groovebench("compare", scene, "--out", out)
    assert_refused(proc, "option --out:")
    assert snapshot(folder.parent) == before
    if out.startswith("/proc/") or out.startswith("/sys/"):
        assert not Path(out).exists()


def test_an_out_in_a_read_only_folder_exits_2(workspace):
    scene, _ = workspace
    locked = scene.parent / "locked"
    locked.mkdir()
    if os.geteuid() == 0:
        # file modes do not stop root: a read-only file system does, mounted over the folder in
        # a mount namespace of the run's own (gone when it exits)
        wrap = ["unshare", "--mount", "sh", "-c", 'mount -t tmpfs -o ro,size=64k tmpfs "$0" && exec "$@"', locked]
    else:
        locked.chmod(0o555)
        wrap = []
    try:
        for out, message in ((locked, f"option --out: {locked} is not writable"),
                             (locked / "new", f"option --out: cannot create {locked / 'new'}: {locked} is not writable")):
            proc = groovebench("compare", scene, "--out", out, wrap=wrap)
            assert "mount:" not in proc.stderr and "unshare:" not in proc.stderr, proc.stderr
            assert_refused(proc, message)
            assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


# --------------------------------------------------------------------------- scene names

@pytest.mark.parametrize("field, value", [("name", "../evil"), ("name", "{abs}"), ("view", "../../../x")])
def test_a_name_that_would_write_outside_out_exits_2_and_writes_nothing(tmp_path, field, value):
    top = tmp_path / "top"
    top.mkdir()
    value = value.format(abs=tmp_path / "abs")
    scene = tiny(top, **{field: value})
    out = top / "a" / "b" / "out"
    before = snapshot(tmp_path)
    proc = groovebench("compare", scene, "--out", out)
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert f"{scene}: " in proc.stderr and "Traceback" not in proc.stderr
    assert snapshot(tmp_path) == before


def test_baselines_update_of_a_name_that_leaves_the_baseline_dir_exits_2(tmp_path):
    scene = tiny(tmp_path, name="../../x")
    folder = tmp_path / "a" / "b" / "baselines"
    folder.mkdir(parents=True)
    before = snapshot(tmp_path)
    proc = groovebench("baselines", "update", scene, "--baseline-dir", folder)
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("command", [["compare"], ["bench"], ["baselines", "update"]])
def test_two_scene_files_of_one_name_exit_2_and_write_nothing(workspace, command):
    scene, out = workspace
    other = tiny(scene.parent, file="other.toml")  # another file, the same name 'tiny'
    before = snapshot(out.parent)
    where = ["--baseline-dir", out] if command[0] == "baselines" else ["--out", out]
    proc = groovebench(*command, scene, other, *where)
    assert_refused(proc, f"{other}: name: 'tiny' is also the name of {scene}")
    assert snapshot(out.parent) == before


# --------------------------------------------------------------------------- runs and crashes

@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished compare run of the tiny scene: (scene file, output folder, process)."""
    top = tmp_path_factory.mktemp("finished")
    scene = tiny(top)
    out = top / "out"
    proc = groovebench("compare", scene, "--out", out, "--frames", "1")
    return scene, out, proc


def test_a_run_that_meets_its_bounds_exits_0_with_its_report(finished):
    scene, out, proc = finished
    assert proc.returncode == 0, proc.stderr[-3000:]
    records = read_results(out / "results.json")
    assert [(r["view"], r["light"]) for r in records] == [("oblique", "key"), ("oblique", "low_sun")]
    assert all(r["passed"] for r in records)
    for record in records:
        for image in record["images"].values():
            assert (out / image).is_file(), image
    assert not (out / "groovebench-error.log").exists()


def _copy_tree(src: Path, dst: Path) -> None:
    for path in sorted(src.rglob("*")):
        target = dst / path.relative_to(src)
        if path.is_dir():
            target.mkdir(parents=True, exist_ok=True)
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(path.read_bytes())


def _one_error_line(proc) -> str:
    lines = [line for line in proc.stderr.splitlines() if line.startswith("groovebench: ")]
    assert len(lines) == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    return lines[0]


def test_a_crash_keeps_the_previous_report_and_says_where_it_happened(finished, tmp_path):
    scene, done, _ = finished
    out = tmp_path / "out"
    _copy_tree(done, out)
    report = {name: (out / name).read_bytes() for name in ("index.html", "results.json")}
    proc = groovebench("compare", scene, "--out", out, "--frames", "1", crash_at=1)
    assert proc.returncode == 3, proc.stderr[-3000:]
    line = _one_error_line(proc)
    assert line.startswith("groovebench: internal error while rendering the reference of tiny oblique/key "
                           f"({scene})"), line
    assert "ZeroDivisionError: injected for the test" in line and str(out / "groovebench-error.log") in line
    log = (out / "groovebench-error.log").read_text()
    assert "Traceback (most recent call last)" in log and "reference/render.py" in log
    # the earlier report is whole: the crash came before this run's first comparison finished
    assert {name: (out / name).read_bytes() for name in report} == report


def test_a_crash_mid_run_keeps_the_finished_records_in_the_report(finished, tmp_path):
    scene, _, _ = finished
    out = tmp_path / "out"
    proc = groovebench("compare", scene, "--out", out, "--frames", "1", crash_at=2)
    assert proc.returncode == 3, proc.stderr[-3000:]
    assert "rendering the reference of tiny oblique/low_sun" in _one_error_line(proc)
    records = read_results(out / "results.json")
    assert [(r["view"], r["light"]) for r in records] == [("oblique", "key")]
    assert "oblique" in (out / "index.html").read_text()
    for image in records[0]["images"].values():
        assert (out / image).is_file(), image
    assert (out / "groovebench-error.log").is_file()


def test_a_later_good_run_removes_the_error_log_of_a_crash(finished, tmp_path):
    scene, done, _ = finished
    out = tmp_path / "out"
    _copy_tree(done, out)
    (out / "groovebench-error.log").write_text("an earlier crash\n")
    proc = groovebench("compare", scene, "--out", out, "--frames", "1")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not (out / "groovebench-error.log").exists()


# --------------------------------------------------------------------------- writers

def test_inside_refuses_every_name_that_is_not_one_plain_component(tmp_path):
    from reports._atomic import OutputPathError, inside
    from scenes.errors import GroovebenchError

    assert inside(tmp_path, "scene", "view-light-center") == tmp_path / "scene" / "view-light-center"
    assert issubclass(OutputPathError, GroovebenchError)
    for name in ("..", ".", "", "../evil", "/tmp/x", "a/b", "nul\0"):
        with pytest.raises(OutputPathError):
            inside(tmp_path, "scene", name)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    root = tmp_path / "root"
    root.mkdir()
    (root / "link").symlink_to(outside)
    with pytest.raises(OutputPathError, match="outside its folder"):
        inside(root, "link", "x.png")


def test_compare_view_refuses_a_scene_built_in_code_whose_names_leave_out(tmp_path, prepare):
    """Names the loader would refuse, given in code: the writer's own check stops them."""
    from groovebench.compare import Settings, compare_view
    from reports._atomic import OutputPathError
    from scenes.loader import load_scene

    scene = load_scene(tiny(tmp_path))
    out = tmp_path / "x" / "out"
    out.mkdir(parents=True)
    settings = Settings(timing_frames=1, timing_warmup=0, timing_rounds=1, timing_budget_ms=0.0)
    view, light = scene.views[0], scene.lights[0]
    cases = [replace(scene, name="../evil"), replace(scene, name=str(tmp_path / "abs")),
             replace(scene, views=(replace(view, name="../../../x"),))]
    before = snapshot(tmp_path)
    for bad in cases:
        with pytest.raises(OutputPathError):
            compare_view(bad, prepare(bad), bad.views[0], light, settings, out)
    assert snapshot(tmp_path) == before


def test_baselines_refuse_a_scene_name_that_leaves_the_baseline_dir(tmp_path):
    from groovebench import baselines
    from reports._atomic import OutputPathError
    from scenes.loader import load_scene

    scene = replace(load_scene(tiny(tmp_path)), name="../../x")
    folder = tmp_path / "a" / "b"
    folder.mkdir(parents=True)
    record = {"scene": scene.name, "view": "oblique", "light": "key", "mode": "center", "width": 32, "height": 24,
              "samples_reference": 1, "samples_realtime": 1}
    before = snapshot(tmp_path)
    with pytest.raises(OutputPathError):
        baselines.update_scene(folder, scene, [record], "test")
    with pytest.raises(baselines.BaselineError, match="provenance file of scene 'tiny'"):
        baselines.paths(folder, "tiny.provenance")
    assert snapshot(tmp_path) == before
