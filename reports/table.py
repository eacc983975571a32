"""Text tables of result records: fixed-width (terminal / pytest summary) and Markdown."""

from __future__ import annotations

import math

# (header, record key, formatter)


def _num(fmt: str, scale: float = 1.0):
    def f(v):
        if v is None or isinstance(v, bool):
            return "-"
        try:
            x = float(v)
        except (TypeError, ValueError):
            return str(v)
        if math.isnan(x):
            return "-"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        if fmt == "d":
            return str(int(round(x * scale)))
        return format(x * scale, fmt)
    return f


def _text(v):
    return "-" if v is None else str(v)


COLUMNS = (
    ("scene", "scene", _text),
    ("view", "view", _text),
    ("light", "light", _text),
    ("mode", "mode", _text),
    ("spp", "samples_reference", _num("d")),
    ("k*k", "samples_realtime", _num("d")),
    ("rel_rmse", "rel_rmse", _num(".2e")),
    ("psnr", "psnr", _num(".2f")),
    ("flip", "flip", _num(".4f")),
    ("facet%", "facet_agreement", _num(".2f", 100.0)),
    ("shadow%", "shadow_agreement", _num(".2f", 100.0)),
    ("frame_ms", "frame_ms", _num(".3f")),
    ("overhead", "overhead_ratio", _num(".2f")),
)
_NUMERIC = {"spp", "k*k", "rel_rmse", "psnr", "flip", "facet%", "shadow%", "frame_ms", "overhead"}


def _rows(records) -> list[list[str]]:
    if records is None:
        raise ValueError("records: expected a list of dicts, got None")
    rows = []
    for i, rec in enumerate(records):
        if not isinstance(rec, dict):
            raise ValueError(f"records[{i}]: expected a dict, got {type(rec).__name__}")
        rows.append([fmt(rec.get(key)) for _, key, fmt in COLUMNS])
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
