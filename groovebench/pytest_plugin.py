"""pytest plugin: tests hand result records to ``record_result``; the run writes one report.

Records, never printed lines, are the report's source. Each process (xdist workers included)
appends its records to its own JSON-lines file under ``REPORT_DIR/.records``; the controlling
process merges them at the end into ``results.json``, ``index.html`` and ``summary.md`` (all
written atomically) and prints them as a table.

A run writes its images into a folder of its own, ``REPORT_DIR/run-<id>/``, and removes the
folders of earlier runs only after its own ``index.html`` has replaced theirs: an interrupted
run leaves the earlier report whole, images included.

Baselines (``groovebench.baselines``): ``--update-baselines`` makes this run's figures the new
baselines (written at the end of the run, not at all if the run is interrupted); otherwise the
tests judge their records against them. ``--baseline-dir`` chooses the folder (default
``baselines/`` at the repository root).

Enabled by ``-p groovebench.pytest_plugin`` (pyproject.toml's addopts); ``--report-dir``
chooses the folder (default ``test-report``).
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import time
from pathlib import Path

import pytest

_RECORDS = ".records"
_RUN_ENV = "GROOVEBENCH_REPORT_RUN"
_RUN_PREFIX = "run-"
_STATE = {"interrupted": False}


def pytest_addoption(parser):
    parser.addoption("--report-dir", default="test-report", help="where result records, images and the HTML report go")
    group = parser.getgroup("groovebench baselines")
    group.addoption("--update-baselines", action="store_true", default=False,
                    help="write this run's figures as the new baselines instead of judging against them")
    group.addoption("--baseline-dir", default=None,
                    help="folder of the baselines (default: baselines/ at the repository root)")


def _is_worker(config) -> bool:
    return hasattr(config, "workerinput")


def report_dir_of(config) -> Path:
    return Path(config.getoption("--report-dir")).resolve()


def baseline_dir_of(config) -> Path:
    from groovebench.baselines import BaselineError, folder_or_default

    try:
        return folder_or_default(config.getoption("--baseline-dir"), config.getoption("--update-baselines")).resolve()
    except BaselineError as exc:  # an installed groovebench's plugin updating, with no checkout's baselines/
        raise pytest.UsageError(str(exc)) from None


def _run_name() -> str:
    # Set by the controlling process before xdist starts its workers, which inherit it.
    return os.environ[_RUN_ENV]


def pytest_configure(config):
    config.addinivalue_line("markers", "cpu_lock_free: the test does not hold the CPU lock (it waits on a subprocess that times frames)")
    if not _is_worker(config):
        os.environ[_RUN_ENV] = f"{_RUN_PREFIX}{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
        _STATE["interrupted"] = False
        records = report_dir_of(config) / _RECORDS
        shutil.rmtree(records, ignore_errors=True)
        records.mkdir(parents=True, exist_ok=True)
        from groovebench import cpu_lock

        # this session's lock (its workers and the CLI runs its tests start inherit it): another
        # session on the host times and renders without waiting for this one
        os.environ[cpu_lock.ENV] = str(records / "timing.lock")
        config._groovebench_outcomes = {}


def pytest_keyboard_interrupt(excinfo):
    # Ctrl-C or a signal: the run is incomplete, so nothing of it may replace the earlier report
    # or the baselines. (xdist's maxfail stop arrives here as its "Interrupted" and is a normal end.)
    if type(excinfo.value).__name__ != "Interrupted":
        _STATE["interrupted"] = True


def _interrupted() -> bool:
    return _STATE["interrupted"]


class _Outcomes:
    """Per test: 'passed', 'failed', 'skipped', 'xfailed' (an expected failure, which pytest
    reports as skipped) or 'error' (setup/teardown failures); registered
    in the controlling process, where xdist forwards every worker's reports."""

    def __init__(self):
        self.by_test: dict[str, str] = {}
        self.longrepr: dict[str, str] = {}

    def pytest_runtest_logreport(self, report):
        if report.when == "call" or (report.when == "setup" and not report.passed):
            outcome = report.outcome if report.when == "call" else ("skipped" if report.skipped else "error")
            if report.skipped and hasattr(report, "wasxfail"):
                outcome = "xfailed"
            self.by_test[report.nodeid] = outcome
            if report.failed:
                self.longrepr[report.nodeid] = str(report.longrepr)[-2000:]
        elif report.when == "teardown" and report.failed:
            self.by_test[report.nodeid] = "error"

    def counts(self) -> dict[str, int]:
        out = {"passed": 0, "failed": 0, "error": 0, "skipped": 0}
        for outcome in self.by_test.values():
            out[outcome] = out.get(outcome, 0) + 1
        return out


@pytest.hookimpl(trylast=True)
def pytest_sessionstart(session):
    if not _is_worker(session.config):
        session.config._groovebench_tests = _Outcomes()
        session.config.pluginmanager.register(session.config._groovebench_tests, "groovebench-outcomes")


@pytest.fixture(autouse=True)
def _cpu_lock_shared(request):
    """Every test holds the session's CPU lock shared (``groovebench.cpu_lock``), so frame timing
    (which takes it exclusively) never runs beside another test's work. A test that waits on a Groovebench
    subprocess is marked ``cpu_lock_free``: holding the lock, it would block that process's timing."""
    if request.node.get_closest_marker("cpu_lock_free"):
        yield
        return
    from groovebench import cpu_lock

    with cpu_lock.shared():
        yield


@pytest.fixture(scope="session")
def report_dir(pytestconfig) -> Path:
    """The folder where tests write their images (this run's own); the report links them."""
    folder = report_dir_of(pytestconfig) / _run_name()
    folder.mkdir(parents=True, exist_ok=True)
    return folder


class Baselines:
    """What the tests judge their records against (or, with ``--update-baselines``, collect)."""

    def __init__(self, folder: Path, update: bool):
        self.dir, self.update = folder, update

    def judge(self, scene, record: dict, nodeid: str) -> list[str]:
        """Failure messages of ``record`` against its baseline (none while updating)."""
        from groovebench import baselines

        if self.update:
            record["baseline"] = {"status": "updating", "key": baselines.entry_key(record),
                                  "file": str(baselines.paths(self.dir, scene.name)[0])}
            record["regressions"] = []
            return []
        return baselines.judge(scene, record, self.dir, nodeid)


@pytest.fixture(scope="session")
def baselines(pytestconfig) -> Baselines:
    """The run's baselines, every file of the folder read and checked first
    (``groovebench.baselines.check_folder``): an unusable one is an error of each test that
    judges against them, naming the file and key, before the test renders anything. While
    updating they are not read (an unusable file is replaced whole)."""
    from groovebench import baselines

    folder, update = baseline_dir_of(pytestconfig), pytestconfig.getoption("--update-baselines")
    if not update:
        baselines.check_folder(folder)
    return Baselines(folder, update)


@pytest.fixture
def record_result(pytestconfig, request):
    """Call with a result record (a dict); it lands in the run's report, tagged with the test."""
    worker = pytestconfig.workerinput["workerid"] if _is_worker(pytestconfig) else "main"
    path = report_dir_of(pytestconfig) / _RECORDS / f"{worker}-{os.getpid()}.jsonl"
    run = _run_name()

    def record(entry: dict) -> None:
        # image paths are relative to the run's folder; the report sits one level up
        images = {k: f"{run}/{v}" for k, v in (entry.get("images") or {}).items()}
        entry = {**entry, "images": images, "test": request.node.nodeid}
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
    return sorted(_merge_timings(records),
                  key=lambda r: (r.get("scene", ""), r.get("view", ""), r.get("light", ""), r.get("mode", "")))


def _merge_timings(records: list[dict]) -> list[dict]:
    """Records of ``stage`` "timing" (tests/test_frame_times.py) give their timing figures to the
    accuracy record of the same case; one whose case has no accuracy record in this run (a run
    of the timing tests alone) is dropped: the report is of comparisons."""
    from groovebench.timing import TIMING_KEYS

    def case(r):
        return tuple(r.get(k) for k in ("scene", "view", "light", "mode", "technique"))

    timings = {case(r): r for r in records if r.get("stage") == "timing"}
    out = [r for r in records if r.get("stage") != "timing"]
    for r in out:
        timed = timings.get(case(r))
        if timed is not None:
            r.update({k: timed[k] for k in TIMING_KEYS if k in timed})
            r["speed_notes"] = timed.get("speed_notes") or []
    return out


def _update_baselines(config, records: list[dict], command: str) -> list[str]:
    from groovebench import baselines
    from scenes.loader import load_scene

    by_scene: dict[str, list[dict]] = {}
    refused = []
    for r in records:
        if (r.get("baseline") or {}).get("status") != "updating":
            continue
        absolute = [f for f in r.get("failures") or [] if "regressed" not in f and "accept it with" not in f]
        if absolute:  # a run that breaks the absolute bounds must not become the new normal
            refused.append(f"{r['scene']} {r['view']} {r['light']}: not written, it fails its bounds ({absolute[0]})")
            continue
        by_scene.setdefault(r["scene"], []).append(r)
    written = list(refused)
    for name, recs in sorted(by_scene.items()):
        scene = load_scene(recs[0]["scene_file"])
        path = baselines.update_scene(baseline_dir_of(config), scene, recs, command)
        written.append(f"{path} ({len(recs)} entries from this run)")
    return written


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session, exitstatus):
    config = session.config
    if _is_worker(config):
        return
    records = _collect(config)
    config._groovebench_records = records
    outcomes = getattr(config, "_groovebench_tests", None)
    command = "pytest " + " ".join(shlex.quote(a) for a in config.invocation_params.args)
    if config.getoption("--update-baselines"):
        if _interrupted():
            config._groovebench_baselines = ["none written: the run was interrupted"]
        else:
            config._groovebench_baselines = _update_baselines(config, records, command)
    if not records or _interrupted():
        config._groovebench_report_kept = bool(records)
        return
    from reports.html import write_html_report
    from reports.results import write_json
    from reports.table import write_markdown_summary

    out = report_dir_of(config)
    tests = outcomes.counts() if outcomes else None
    failed_tests = dict(outcomes.longrepr) if outcomes else {}
    write_json(out / "results.json", records)
    write_html_report(records, out, title="Groovebench test report", command=command, tests=tests)
    write_markdown_summary(out / "summary.md", records, title="Groovebench test report", command=command,
                           tests=tests, failed_tests=failed_tests)
    # The new report is in place: earlier runs' images are no longer linked from anywhere.
    current = _run_name()
    for old in out.glob(f"{_RUN_PREFIX}*"):
        if old.is_dir() and old.name != current:
            shutil.rmtree(old, ignore_errors=True)


def pytest_terminal_summary(terminalreporter, config):
    written = getattr(config, "_groovebench_baselines", None)
    if written is not None:
        terminalreporter.section("groovebench baselines")
        for line in written or ["none written: no test produced a record"]:
            terminalreporter.write_line(f"wrote {line}" if not line.startswith("none") else line)
    if getattr(config, "_groovebench_report_kept", False):
        terminalreporter.write_line("groovebench: run interrupted; the earlier report was left as it was")
        return
    records = getattr(config, "_groovebench_records", None)
    if not records:
        return
    from reports.table import format_table

    terminalreporter.section("groovebench results")
    terminalreporter.write_line(format_table(records))
    terminalreporter.write_line(f"report: {report_dir_of(config) / 'index.html'}")
    terminalreporter.write_line(f"summary: {report_dir_of(config) / 'summary.md'}")
