"""Result records in -> JSON, EXR/PNG images, HTML report, text tables."""

from .exr import read_exr, write_exr
from .html import write_html_report
from .images import write_png
from .results import IMAGE_KEYS, RECORD_KEYS, read_results, to_jsonable, write_json
from .table import format_table, markdown_table

__all__ = ["read_exr", "write_exr", "write_html_report", "write_png", "IMAGE_KEYS", "RECORD_KEYS",
           "read_results", "to_jsonable", "write_json", "format_table", "markdown_table"]
