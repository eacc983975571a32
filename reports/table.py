"""Text tables of result records: fixed-width (terminal / pytest summary) and Markdown."""

from __future__ import annotations

import math
from pathlib import Path

from ._atomic import atomic_open
from .results import frame_timing_of, write_json

# (header, record key or a function of the record, formatter)


def format_number(v, fmt: str, scale: float = 1.0, unit: str = "") -> str:
    """A figure for a report: '-' for missing or NaN, 'inf' for infinite, else ``fmt`` ('d' for an
    integer) of ``v * scale`` followed by ``unit``; text that is no number is shown as it is."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return "-" if v is None else str(v)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return (str(int(round(x * scale))) if fmt == "d" else format(x * scale, fmt)) + unit


def _num(fmt: str, scale: float = 1.0):
    return lambda v: "-" if v is None or isinstance(v, bool) else format_number(v, fmt, scale)


def _text(v):
    return "-" if v is None else str(v)


COLUMNS = (
    ("scene", "scene", _text),
    ("view", "view", _text),
    ("light", "light", _text),
    ("mode", "mode", _text),
    ("technique", "technique", _text),
    ("spp", "samples_reference", _num("d")),
    ("k*k", "samples_realtime", _num("d")),
    ("rel_rmse", "rel_rmse", _num(".2e")),
    ("psnr", "psnr", _num(".2f")),
    ("flip", "flip", _num(".4f")),
    ("facet%", "facet_agreement", _num(".2f", 100.0)),
    ("shadow%", "shadow_agreement", _num(".2f", 100.0)),
    ("frame_ms", "frame_ms", _num(".3f")),
    ("overhead", "overhead_ratio", _num(".2f")),
    # which program frame_ms and overhead timed (deployed or aov), and the AOV program's time beside it
    ("timing", frame_timing_of, _text),
    ("aov_ms", "aov_frame_ms", _num(".3f")),
    ("memory_kb", "memory_kb", _num(".1f")),
    ("verdict", lambda r: {True: "passed", False: "FAILED", None: "not judged"}.get(r.get("passed"), "-"), _text),
)
_NUMERIC = {"spp", "k*k", "rel_rmse", "psnr", "flip", "facet%", "shadow%", "frame_ms", "overhead", "aov_ms",
            "memory_kb"}


def _rows(records) -> list[list[str]]:
    if records is None:
        raise ValueError("records: expected a list of dicts, got None")
    rows = []
    for i, rec in enumerate(records):
        if not isinstance(rec, dict):
            raise ValueError(f"records[{i}]: expected a dict, got {type(rec).__name__}")
        rows.append([fmt(key(rec) if callable(key) else rec.get(key)) for _, key, fmt in COLUMNS])
    return rows


def format_table(records) -> str:
    """Fixed-width table: a header line, a rule, one line per record (numbers right-aligned)."""
    rows = _rows(records)
    heads = [h for h, _, _ in COLUMNS]
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(heads)]

    def line(cells):
        return "  ".join(c.rjust(w) if h in _NUMERIC else c.ljust(w)
                         for c, w, h in zip(cells, widths, heads)).rstrip()

    out = [line(heads), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in rows]
    return "\n".join(out)


def markdown_table(records) -> str:
    """GitHub-flavoured Markdown table of the same columns ('|' in text is escaped)."""
    rows = _rows(records)
    heads = [h for h, _, _ in COLUMNS]

    def cell(s):
        return s.replace("|", "\\|")

    out = ["| " + " | ".join(heads) + " |",
           "|" + "|".join("---:" if h in _NUMERIC else "---" for h in heads) + "|"]
    out += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _fig(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.6g}" if isinstance(v, (int, float)) else str(v)


def _code(s: str) -> str:
    return "`" + str(s).replace("`", "'") + "`"


def markdown_summary(records, title: str = "Groovebench", command: str | None = None,
                     tests: dict | None = None, failed_tests: dict | None = None) -> str:
    """A CI job summary: the verdict and counts, then each failure with its figures against
    their baselines and the command that accepts it, then the table of every record."""
    rows = _rows(records)  # validates
    del rows
    failed = [r for r in records if r.get("passed") is False]
    n_regressed = sum(bool(r.get("regressions")) for r in failed)
    verdict_failed = bool(failed) or bool(tests and (tests.get("failed") or tests.get("error")))
    out = [f"# {title}", ""]
    counts = []
    if tests:
        counts.append("tests: " + ", ".join(f"{n} {k}" for k, n in tests.items() if n))
    counts.append(f"records: {len(records)}, {sum(r.get('passed') is True for r in records)} passed, "
                  f"{len(failed)} failed ({n_regressed} against their baselines)")
    out.append(f"**{'FAILED' if verdict_failed else 'passed'}** · " + " · ".join(counts))
    if command:
        out += ["", f"command: {_code(command)}"]
    if failed:
        out += ["", "## Failures", ""]
    for r in failed:
        out += [f"### {r.get('scene')} · {r.get('view')} · {r.get('light')} · {r.get('mode')}"
                + (f" · {r['technique']}" if r.get("technique") else ""), ""]
        if r.get("test"):
            out += [f"test: {_code(r['test'])}", ""]
        out += [f"- {m}" for m in r.get("failures") or []]
        figures = (r.get("baseline") or {}).get("figures") or {}
        if figures:
            out += ["", "| figure | value | baseline | tolerance | |", "|---|---:|---:|---|---|"]
            for name, f in figures.items():
                mark = "**regressed**" if f.get("regressed") else "ok"
                out.append(f"| {name} | {_fig(f.get('value'))} | {_fig(f.get('baseline'))} | "
                           f"{str(f.get('tolerance', '')).replace('|', '/')} | {mark} |")
        notes = (r.get("baseline") or {}).get("notes") or []
        if notes:
            out += [""] + [f"note: {n}" for n in notes]
        accept = (r.get("baseline") or {}).get("accept") or []
        if accept and r.get("regressions"):
            out += ["", "accept the change if it is intended: " + " or ".join(_code(c) for c in accept)]
        out.append("")
    recorded = {r.get("test") for r in records}
    others = sorted(t for t in (failed_tests or {}) if t not in recorded)
    if others:
        out += ["## Failed tests without a record", ""] + [f"- {_code(t)}" for t in others] + [""]
    out += ["", "<details><summary>all records</summary>", "", markdown_table(records), "", "</details>", ""]
    return "\n".join(out)


def write_markdown_summary(path, records, **kwargs):
    """``markdown_summary`` written atomically to ``path``."""
    with atomic_open(Path(path), "w") as fp:
        fp.write(markdown_summary(records, **kwargs))
    return Path(path)


def partial_note(done: int | None, total: int | None) -> list[str]:
    """The Markdown line of a report written mid-run (a study rewrites its report after every
    scene): how many of its scenes it holds; none once all are in, or where the counts are unknown."""
    if done is None or total is None or done >= total:
        return []
    return [f"- **partial: {done} of {total} scenes** (the run was still going, or was stopped, when this was written)"]


def partial_name(name: str, partial: bool) -> str:
    """The file a study writes its report to: ``name`` once the run is complete, else
    ``stem.partial.suffix`` beside it (rewritten after every scene), so a run that stops early
    leaves the last complete report as it was and the scenes it did beside it."""
    if not partial:
        return name
    stem, dot, suffix = name.partition(".")
    return f"{stem}.partial{dot}{suffix}"


def remove_partials(folder, names) -> None:
    """Remove the partial reports (``partial_name``) of ``names`` in ``folder`` once the complete
    ones are written."""
    for name in names:
        (Path(folder) / partial_name(name, True)).unlink(missing_ok=True)


def write_reports(folder, files: dict, done: int, total: int) -> None:
    """A study's report files written into ``folder``, each atomically: a ``str`` value as text,
    any other as JSON. Until ``done`` of ``total`` scenes are in, under their partial names
    (``partial_name``), beside the last complete report; then under their own, and the partial
    files are removed."""
    partial = done < total
    for name, content in files.items():
        path = Path(folder) / partial_name(name, partial)
        if isinstance(content, str):
            with atomic_open(path, "w") as fp:
                fp.write(content)
        else:
            write_json(path, content)
    if not partial:
        remove_partials(folder, files)
