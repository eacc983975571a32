"""Self-contained HTML report of result records (inline CSS and JS, no external assets).

Images are referenced by the records' relative paths (``record["images"]``), so the page is
meant to sit in the folder the paths are relative to.
"""

from __future__ import annotations

import datetime as _dt
import html as _html
from pathlib import Path
from urllib.parse import quote

from ._atomic import atomic_open
from .table import format_number

_FIGURES = (
    ("realtime_png", "real-time"),
    ("reference_png", "reference"),
    ("diff_png", "diff (x16)"),
    ("flip_png", "FLIP map"),
    ("error_png", "error map"),
    ("mismatch_png", "geometric mismatch"),
)
_OPTIONAL_FIGURES = {"mismatch_png", "diff_png"}

_CSS = """
body{font:14px/1.4 system-ui,-apple-system,"Segoe UI",sans-serif;margin:0 1.5em 2em;color:#222;background:#fafafa}
header{border-bottom:1px solid #ccc;margin-bottom:1em}
h1{font-size:1.6em;margin:.6em 0 .2em}
code{background:#eee;padding:.1em .3em;border-radius:3px;word-break:break-all}
.summary td,.summary th{text-align:left;padding:.1em 1em .1em 0;vertical-align:top}
.controls{position:sticky;top:0;background:#fafafa;padding:.5em 0;z-index:1;border-bottom:1px solid #ddd}
.controls input[type=search]{width:24em;font-size:1em;padding:.3em}
.rec{background:#fff;border:1px solid #ddd;border-left:6px solid #999;margin:1em 0;padding:.5em 1em;border-radius:4px}
.rec.fail{border-left-color:#c62828}.rec.pass{border-left-color:#2e7d32}
.rec h2{font-size:1.15em;margin:.2em 0 .4em}
.badge{display:inline-block;font-size:.8em;padding:.1em .5em;border-radius:3px;color:#fff;background:#777;margin-left:.5em;vertical-align:middle}
.fail .badge{background:#c62828}.pass .badge{background:#2e7d32}
.failures{color:#c62828;margin:.2em 0 .5em}
.figs{display:flex;flex-wrap:wrap;gap:.8em}
figure{margin:0;text-align:center}
figure img{width:256px;height:auto;image-rendering:pixelated;border:1px solid #ccc;background:#000;display:block}
figure .missing{width:256px;height:64px;line-height:64px;border:1px dashed #bbb;color:#999}
figcaption{font-size:.85em;color:#555}
table.nums{border-collapse:collapse;margin:.6em 0;font-size:.9em}
table.nums th,table.nums td{border:1px solid #e0e0e0;padding:.15em .6em;text-align:right}
table.nums th{background:#f3f3f3;font-weight:600}
.hidden{display:none}
table.base{border-collapse:collapse;margin:.6em 0;font-size:.9em}
table.base th,table.base td{border:1px solid #e0e0e0;padding:.15em .6em;text-align:right}
table.base th{background:#f3f3f3}
table.base td.tol{text-align:left;color:#555}
table.base tr.regressed td{background:#fdecea;color:#b71c1c;font-weight:600}
.baseline-missing{background:#fdecea;border:1px solid #c62828;padding:.3em .6em;border-radius:3px}
.accept{margin:.4em 0}.accept code{background:#fff8e1}
.notes{color:#8d6e00}
.muted{color:#777}
"""

_JS = """
(function(){
  var box=document.getElementById('filter'), only=document.getElementById('failedonly');
  var recs=document.querySelectorAll('.rec'), count=document.getElementById('shown');
  // A link can carry the filter: index.html#filter=v_groove%20grazing&failed
  var params=new URLSearchParams(location.hash.replace(/^#/,'') || location.search.replace(/^\\?/,''));
  if(params.has('filter')) box.value=params.get('filter');
  if(params.has('failed')) only.checked=true;
  function remember(){
    var p=new URLSearchParams(); if(box.value) p.set('filter',box.value); if(only.checked) p.set('failed','');
    try{ history.replaceState(null,'',p.toString()?'#'+p.toString():location.pathname+location.search); }catch(e){}
  }
  box.addEventListener('input',remember); only.addEventListener('change',remember);
  function apply(){
    var terms=box.value.toLowerCase().split(/\\s+/).filter(Boolean), n=0;
    recs.forEach(function(r){
      var key=r.getAttribute('data-key'), ok=terms.every(function(t){return key.indexOf(t)>=0;});
      if(only.checked && !r.classList.contains('fail')) ok=false;
      r.classList.toggle('hidden',!ok); if(ok) n++;
    });
    count.textContent=n;
    document.body.setAttribute('data-filter-applied', box.value+'|'+only.checked);
  }
  box.addEventListener('input',apply); only.addEventListener('change',apply); apply();
})();
"""


def _e(v) -> str:
    return _html.escape("" if v is None else str(v), quote=True)


def _fmt(v, fmt: str = ".4g", scale: float = 1.0, unit: str = "") -> str:
    if v is None or isinstance(v, bool):
        return "-" if v is None else str(v)
    if isinstance(v, (list, tuple)):
        return " x ".join(str(x) for x in v)
    return format_number(v, fmt, scale, unit)


def _status(rec: dict) -> str:
    p = rec.get("passed")
    return "fail" if p is False else ("pass" if p is True else "unjudged")


def _order(records: list[dict]) -> list[dict]:
    rank = {"fail": 0, "unjudged": 1, "pass": 2}
    return sorted(records, key=lambda r: rank[_status(r)])  # stable: keeps the run order inside


def _figure(path, caption: str) -> str:
    if not path:
        return f'<figure><div class="missing">no image</div><figcaption>{_e(caption)}</figcaption></figure>'
    src = _e(quote(str(path).replace("\\", "/"), safe="/._-~"))
    return (f'<figure><a href="{src}"><img src="{src}" alt="{_e(caption)}"></a>'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


def _numbers(rec: dict) -> str:
    cells = [
        ("rmse", _fmt(rec.get("rmse"))),
        ("rel_rmse", _fmt(rec.get("rel_rmse"))),
        ("psnr", _fmt(rec.get("psnr"), ".2f", unit=" dB")),
        ("ssim", _fmt(rec.get("ssim"), ".4f")),
        ("flip", _fmt(rec.get("flip"), ".4f")),
        ("facet", _fmt(rec.get("facet_agreement"), ".2f", 100.0, " %")),
        ("groove", _fmt(rec.get("groove_agreement"), ".2f", 100.0, " %")),
        ("height", _fmt(rec.get("height_agreement"), ".2f", 100.0, " %")),
        ("shadow", _fmt(rec.get("shadow_agreement"), ".2f", 100.0, " %")),
        *([("silhouette px", _fmt(rec.get("silhouette_pixels"))),
           ("silhouette coverage", _fmt(rec.get("silhouette_coverage_agreement"), ".2f", 100.0, " %")),
           ("silhouette rel_rmse", _fmt(rec.get("silhouette_rel_rmse")))] if "silhouette_pixels" in rec else []),
        ("frame_ms", _fmt(rec.get("frame_ms"), ".3f")),
        ("plain_ms", _fmt(rec.get("plain_frame_ms"), ".3f")),
        ("overhead", _fmt(rec.get("overhead_ratio"), ".2f", unit=" x")),
        ("memory", _fmt(rec.get("memory_kb"), ".1f", unit=" KB")),
        ("grid res", _fmt(rec.get("grid_res"))),
        ("data res", _fmt(rec.get("data_res"))),
    ]
    head = "".join(f"<th>{_e(h)}</th>" for h, _ in cells)
    row = "".join(f"<td>{_e(v)}</td>" for _, v in cells)
    return f'<table class="nums"><tr>{head}</tr><tr>{row}</tr></table>'


def _baseline(rec: dict) -> str:
    """Each figure beside its baseline and tolerance (regressions highlighted), and the command
    that accepts this run's figures as the new baseline."""
    info = rec.get("baseline")
    if not info:
        return ""
    parts = []
    status = info.get("status")
    if status == "updating":
        return f'<div class="muted">baseline {_e(info.get("key"))}: being written by this run to {_e(info.get("file"))}</div>'
    if status in ("missing", "invalid", "incomparable"):
        msgs = [m for m in rec.get("regressions") or [] if not m.startswith("if the change")]
        parts.append('<div class="baseline-missing">' + "<br>".join(_e(m) for m in msgs) + "</div>")
    figures = info.get("figures") or {}
    if figures:
        rows = ["<tr><th>figure</th><th>this run</th><th>baseline</th><th>tolerance</th><th></th></tr>"]
        for name, f in figures.items():
            cls = ' class="regressed"' if f.get("regressed") else ""
            mark = "REGRESSED" if f.get("regressed") else "ok"
            rows.append(f'<tr{cls} data-figure="{_e(name)}"><th>{_e(name)}</th><td>{_e(_fmt(f.get("value"), ".6g"))}</td>'
                        f'<td>{_e(_fmt(f.get("baseline"), ".6g"))}</td><td class="tol">{_e(f.get("tolerance"))}</td>'
                        f"<td>{mark}</td></tr>")
        parts.append(f'<table class="base" title="against {_e(info.get("file"))} entry {_e(info.get("key"))}">'
                     + "".join(rows) + "</table>")
    if info.get("notes"):
        parts.append('<div class="notes">' + "<br>".join(_e(n) for n in info["notes"]) + "</div>")
    accept = info.get("accept") or []
    if accept and (rec.get("regressions") or status != "compared"):
        parts.append('<div class="accept">accept this run as the baseline: '
                     + " or ".join(f"<code>{_e(c)}</code>" for c in accept) + "</div>")
    elif accept:
        parts.append(f'<div class="muted">baseline {_e(info.get("file"))} [{_e(info.get("key"))}]; '
                     f'to accept a change: <code>{_e(accept[-1])}</code></div>')
    return "\n".join(parts)


def _record(rec: dict, idx: int) -> str:
    st = _status(rec)
    name = " / ".join(_e(rec.get(k, "?")) for k in ("scene", "view", "light"))
    key = " ".join(str(rec.get(k, "")) for k in ("scene", "view", "light", "mode")).lower()
    badge = {"fail": "FAILED", "pass": "passed", "unjudged": "not judged"}[st]
    parts = [f'<section class="rec {st}" id="rec-{idx}" data-key="{_e(key)}">',
             f'<h2>{name} <span class="muted">&middot; {_e(rec.get("mode", ""))}</span>'
             f'<span class="badge">{badge}</span></h2>']
    failures = rec.get("failures") or []
    if failures:
        parts.append('<ul class="failures">' + "".join(f"<li>{_e(f)}</li>" for f in failures) + "</ul>")
    images = rec.get("images") or {}
    figs = []
    for k, cap in _FIGURES:
        if k in _OPTIONAL_FIGURES and not images.get(k):
            continue
        if k == "error_png" and rec.get("error_scale") is not None:
            cap = f"{cap} (0 .. {_fmt(rec.get('error_scale'))})"
        figs.append(_figure(images.get(k), cap))
    parts.append('<div class="figs">' + "".join(figs) + "</div>")
    parts.append(_baseline(rec))
    parts.append(_numbers(rec))
    meta = []
    if rec.get("width") is not None:
        meta.append(f"{_e(rec.get('width'))}x{_e(rec.get('height'))} px")
    if rec.get("samples_reference") is not None or rec.get("samples_realtime") is not None:
        meta.append(f"spp reference {_e(rec.get('samples_reference'))}, real-time {_e(rec.get('samples_realtime'))}")
    if rec.get("within_validity") is False:
        meta.append("outside the stated validity angle")
    for k, label in (("realtime_exr", "real-time EXR"), ("reference_exr", "reference EXR")):
        if images.get(k):
            meta.append(f'<a href="{_e(quote(str(images[k]).replace(chr(92), "/"), safe="/._-~"))}">{label}</a>')
    legend = rec.get("mismatch_legend") or {}
    if legend and images.get("mismatch_png"):
        meta.append("mismatch colours: " + " ".join(
            f'<span style="color:{_e(colour)}">&#9632;</span> {_e(kind)}' for kind, colour in legend.items()))
    if meta:
        parts.append('<div class="muted">' + " &middot; ".join(meta) + "</div>")
    parts.append("</section>")
    return "\n".join(parts)


def _distinct(records, key) -> list[str]:
    seen = []
    for r in records:
        v = r.get(key)
        if v not in (None, "") and str(v) not in seen:
            seen.append(str(v))
    return seen


def write_html_report(records: list[dict], out_dir, title, command=None, tests: dict | None = None) -> Path:
    """Write ``out_dir/index.html`` (atomically; ``out_dir`` is created) and return its path.
    ``tests``: the run's test outcome counts (e.g. {"passed": 70, "failed": 2}), if known."""
    if records is None or not isinstance(records, (list, tuple)):
        raise ValueError(f"records: expected a list of dicts, got {type(records).__name__}")
    for i, r in enumerate(records):
        if not isinstance(r, dict):
            raise ValueError(f"records[{i}]: expected a dict, got {type(r).__name__}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_fail = sum(_status(r) == "fail" for r in records)
    n_pass = sum(_status(r) == "pass" for r in records)
    n_none = len(records) - n_fail - n_pass
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    summary = [
        ("records", f"{len(records)}: <b>{n_pass}</b> passed, <b style=\"color:#c62828\">{n_fail}</b> failed, "
                    f"{n_none} not judged"),
        ("GL renderer", "<br>".join(_e(s) for s in _distinct(records, "gl_renderer")) or "-"),
        ("Mitsuba variant", ", ".join(_e(s) for s in _distinct(records, "mitsuba_variant")) or "-"),
        ("generated", _e(now)),
    ]
    n_regressed = sum(bool(r.get("regressions")) for r in records if _status(r) == "fail")
    if n_regressed:
        summary[0] = (summary[0][0], summary[0][1] + f" ({n_regressed} against their baselines)")
    if tests:
        summary.insert(0, ("tests", ", ".join(f"{_e(n)} {_e(k)}" for k, n in tests.items() if n)))
    if command:
        summary.insert(0, ("command", f"<code>{_e(command)}</code>"))
    rows = "".join(f"<tr><th>{_e(k)}</th><td>{v}</td></tr>" for k, v in summary)
    body = "\n".join(_record(r, i) for i, r in enumerate(_order(list(records))))
    if not records:
        body = '<p class="muted">No records.</p>'
    page = f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{_e(title)}</title>
<style>{_CSS}</style>
</head>
<body>
<header>
<h1>{_e(title)}</h1>
<table class="summary">{rows}</table>
</header>
<div class="controls">
<input type="search" id="filter" placeholder="filter by scene / view / light" aria-label="filter">
<label><input type="checkbox" id="failedonly"> failed only</label>
<span class="muted"><span id="shown">{len(records)}</span> of {len(records)} shown</span>
</div>
<main>
{body}
</main>
<script>{_JS}</script>
</body>
</html>
"""
    target = out / "index.html"
    with atomic_open(target, "w") as fp:
        fp.write(page)
    return target
