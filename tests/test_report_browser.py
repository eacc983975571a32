"""The HTML report in a real browser: headless Chromium (Debian's ``chromium``; setup.sh installs it).

The report is built the way a run builds it: records judged against a baseline folder (one
failing on a regression, one on a missing baseline, two passing), real PNG files beside the
page. Then Chromium loads it from disk and ``--dump-dom`` gives the DOM after the page's own
script ran: every image decoded (checked by a probe script in a copy of the page, so the page
itself carries no test code), the filter of the URL (``#filter=...``) applied, failures first. A
screenshot must be a PNG of the window's size that is not blank.
"""

from __future__ import annotations

import html
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from groovebench import baselines as B
from reports.html import write_html_report
from reports.images import write_png
from tests.conftest import catalogue_scene

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")


def _chromium() -> str:
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    # A failure, not a skip: without a browser the page is untested, and CI must say so.
    pytest.fail("no headless browser: install Debian's 'chromium' package (setup.sh does)")


def _run(args: list[str], timeout=90) -> subprocess.CompletedProcess:
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
           "--hide-scrollbars", "--allow-file-access-from-files", "--virtual-time-budget=5000", *args]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, f"{' '.join(cmd)} failed ({result.returncode}): {result.stderr[-2000:]}"
    return result


def _images(folder: Path, name: str, seed: int) -> dict[str, str]:
    rng = np.random.default_rng(seed)
    out = {}
    for key in ("realtime_png", "reference_png", "diff_png", "flip_png", "error_png", "mismatch_png"):
        path = folder / "run-1" / name / f"{key.split('_')[0]}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_png(path, rng.integers(0, 256, (120, 160, 3), dtype=np.uint8))
        out[key] = str(path.relative_to(folder))
    return out


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("browser-report")
    bl = folder / "baselines"
    from tests.test_regression import _record

    v_groove, square = catalogue_scene("v_groove"), catalogue_scene("square_groove")
    B.update_scene(bl, v_groove, [_record(v_groove, v.name, lt.name) for v in v_groove.views for lt in v_groove.lights], "t")
    cases = [
        (v_groove, "oblique", "key", {"rel_rmse": 3e-3, "overhead_ratio": 13.0}),  # regressed
        (v_groove, "grazing", "key", {}),  # passes
        (v_groove, "grazing", "low_sun", {}),  # passes
        (square, "oblique", "key", {}),  # no baseline at all
    ]
    records = []
    for i, (scene, view, light, figures) in enumerate(cases):
        rec = _record(scene, view, light, **figures)
        rec["failures"] = B.judge(scene, rec, bl, f"tests/test_accuracy.py::test_center_mode_accuracy[{scene.name}-{view}-{light}]")
        rec["passed"] = not rec["failures"]
        rec["images"] = _images(folder, f"{scene.name}-{view}-{light}", i)
        records.append(rec)
    write_html_report(records, folder, "browser test", command="pytest -n 2", tests={"passed": 2, "failed": 2})
    return folder, records


def _sections(dom: str) -> list[tuple[str, str]]:
    """(class attribute, data-key) of every record section, in page order."""
    return re.findall(r'<section class="(rec [^"]*)" id="rec-\d+" data-key="([^"]*)"', dom)


def test_the_page_loads_with_every_image_decoded(report):
    folder, records = report
    page = (folder / "index.html").read_text()
    # a copy with a probe that writes, once everything loaded, each image's decoded width into the DOM
    probe = ("<script>window.addEventListener('load',function(){var out=[];"
             "document.querySelectorAll('img').forEach(function(i){out.push(i.getAttribute('src')+'='+i.naturalWidth+'x'"
             "+i.naturalHeight);});document.body.setAttribute('data-probe',out.join(' '));});</script>")
    (folder / "probe.html").write_text(page.replace("</body>", probe + "</body>"))
    dom = _run(["--dump-dom", (folder / "probe.html").as_uri()]).stdout
    found = re.search(r'data-probe="([^"]*)"', dom)
    assert found, "the probe never ran: the page did not finish loading"
    sizes = dict(item.rsplit("=", 1) for item in html.unescape(found.group(1)).split())
    expected = {v for r in records for k, v in r["images"].items()}
    assert set(sizes) == expected
    assert all(size == "160x120" for size in sizes.values()), sizes
    assert "<title>browser test</title>" in dom and "2 passed, 2 failed" in dom


def test_failures_come_first_with_their_figures_baselines_and_accept_commands(report):
    folder, _ = report
    dom = _run(["--dump-dom", (folder / "index.html").as_uri()]).stdout
    sections = _sections(dom)
    assert [c.split()[1] for c in (s for s, _ in sections)] == ["fail", "fail", "pass", "pass"]
    assert 'class="regressed" data-figure="rel_rmse"' in dom and 'class="regressed" data-figure="overhead_ratio"' not in dom  # speed: reported, not gated
    assert "no baseline for square_groove grooves/oblique-key-center" in dom
    assert html.escape("groovebench baselines update scenes/catalogue/square_groove.toml") in dom
    assert html.escape("pytest 'tests/test_accuracy.py::test_center_mode_accuracy[v_groove-oblique-key]' --update-baselines", quote=False) in dom


@pytest.mark.parametrize("fragment, visible", [
    ("", ["v_groove oblique key center", "square_groove oblique key center", "v_groove grazing key center",
          "v_groove grazing low_sun center"]),
    ("#filter=v_groove", ["v_groove oblique key center", "v_groove grazing key center", "v_groove grazing low_sun center"]),
    ("#filter=grazing%20low_sun", ["v_groove grazing low_sun center"]),
    ("#filter=v_groove&failed", ["v_groove oblique key center"]),
    ("#failed", ["v_groove oblique key center", "square_groove oblique key center"]),
    ("#filter=no_such_scene", []),
], ids=["none", "scene", "two-terms", "scene-failed-only", "failed-only", "nothing"])
def test_the_filter_in_the_url_is_applied_on_load(report, fragment, visible):
    folder, _ = report
    dom = _run(["--dump-dom", (folder / "index.html").as_uri() + fragment]).stdout
    shown = [key for cls, key in _sections(dom) if "hidden" not in cls.split()]
    assert sorted(shown) == sorted(visible)
    assert f'<span id="shown">{len(visible)}</span> of 4 shown' in dom


def test_a_screenshot_is_a_non_blank_png_of_the_window(report, tmp_path):
    from PIL import Image

    folder, _ = report
    shot = tmp_path / "report.png"
    _run([f"--screenshot={shot}", "--window-size=1200,900", (folder / "index.html").as_uri()])
    with Image.open(shot) as im:
        assert im.format == "PNG" and im.size == (1200, 900)
        pixels = np.asarray(im.convert("RGB"))
    assert pixels.std() > 20, "the screenshot is (nearly) one colour"
    colours = np.unique(pixels.reshape(-1, 3), axis=0)
    assert len(colours) > 1000, f"only {len(colours)} colours: the images did not render"
    # the failure colour of the first record's border is on screen: failures are at the top
    red = np.all(np.abs(pixels.astype(int) - (0xc6, 0x28, 0x28)) < 12, axis=-1)
    assert red[: 600].sum() > 200
