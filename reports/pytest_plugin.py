"""pytest plugin: tests hand result records to ``record_result``; the run writes one report.

Records, never printed lines, are the report's source. Each process (xdist workers included)
appends its records to its own JSON-lines file under ``REPORT_DIR/.records``; the controlling
process merges them at the end into ``results.json`` and ``index.html`` (both written
atomically) and prints them as a table.

Enabled by ``-p reports.pytest_plugin`` (pyproject.toml's addopts); ``--report-dir``
chooses the folder (default ``test-report``).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

_RECORDS = ".records"


def pytest_addoption(parser):
    parser.addoption("--report-dir", default="test-report", help="where result records, images and the HTML report go")


def _is_worker(config) -> bool:
    return hasattr(config, "workerinput")


def report_dir_of(config) -> Path:
    return Path(config.getoption("--report-dir")).resolve()


def pytest_configure(config):
    if not _is_worker(config):
        records = report_dir_of(config) / _RECORDS
        shutil.rmtree(records, ignore_errors=True)
        records.mkdir(parents=True, exist_ok=True)


@pytest.fixture(scope="session")
def report_dir(pytestconfig) -> Path:
    """The folder where tests write their images; the HTML report links them from there."""
    return report_dir_of(pytestconfig)


@pytest.fixture
def record_result(pytestconfig, request):
    """Call with a result record (a dict); it lands in the run's report, tagged with the test."""
    worker = pytestconfig.workerinput["workerid"] if _is_worker(pytestconfig) else "main"
    path = report_dir_of(pytestconfig) / _RECORDS / f"{worker}-{os.getpid()}.jsonl"

    def record(entry: dict) -> None:
        entry = {**entry, "test": request.node.nodeid}
        with open(path, "a") as f:
            f.write(json.dumps(entry, default=_jsonable) + "\n")

    return record


def _jsonable(value):
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (set, tuple)):
        return list(value)
    return str(value)


def _collect(config) -> list[dict]:
    folder = report_dir_of(config) / _RECORDS
    records = []
    for path in sorted(folder.glob("*.jsonl")):
        with open(path) as f:
            records += [json.loads(line) for line in f if line.strip()]
    return sorted(records, key=lambda r: (r.get("scene", ""), r.get("view", ""), r.get("light", ""), r.get("mode", "")))


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session, exitstatus):
    config = session.config
    if _is_worker(config):
        return
    records = _collect(config)
    config._groovebench_records = records
    if not records:
        return
    from reports.html import write_html_report
    from reports.results import write_json

    out = report_dir_of(config)
    write_json(out / "results.json", records)
    write_html_report(records, out, title="Groovebench test report", command="pytest " + " ".join(config.invocation_params.args))


def pytest_terminal_summary(terminalreporter, config):
    records = getattr(config, "_groovebench_records", None)
    if not records:
        return
    from reports.table import format_table

    terminalreporter.section("groovebench results")
    terminalreporter.write_line(format_table(records))
    terminalreporter.write_line(f"report: {report_dir_of(config) / 'index.html'}")
