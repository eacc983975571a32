"""Comparisons spread over a Dask distributed cluster.

One task is one scene file: a worker process loads it, prepares the techniques on its own GL
context and Mitsuba variant (the variant chosen once per process: ``_init_process``), compares
its cases with the pipeline's own code (``groovebench.techniques_pipeline.compare_techniques``:
render, judge, write the images) and returns the records. The client writes each scene's records
as they arrive (``records/SCENE.json``, atomically), so an interrupted run keeps what finished.

Failures. A task is submitted with ``retries=TASK_RETRIES``: when it raises, or its worker is
lost, Dask runs it once more (a lost worker's tasks are rescheduled by the scheduler as well, up to
``distributed.scheduler.allowed-failures``); a task that fails again comes back as one failing
record (``failing_record``) carrying the error and its traceback, never as a lost one.

Sharing. Workers write images under the output folder and the reference cache
(``groovebench.refcache``, keyed by the scene's content, the view, light, sampling, versions and
code, written atomically), so workers on several hosts need both on a shared file system (or
each host its own cache: entries are never wrong, only rendered twice).

Resuming (``plan``). A scene's record file carries ``job_key``: the scene's content hash, the
settings, the techniques, the cases and ``pipeline_code_hash``. A run skips a scene whose record
file has the same key and no failing record, so a corpus run can be stopped and started again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from groovebench.compare import Settings
from scenes.errors import GroovebenchError

#: Dask reruns a failed task this many times before its failure is the record.
TASK_RETRIES = 1
#: The folder of per-scene record files, inside the output folder.
RECORDS = "records"
_ROOT = Path(__file__).resolve().parent.parent
#: What a record depends on besides the scene: the renderers, the metrics, the pipeline's judging.
_CODE = ("scenes/*.py", "realtime/*.py", "realtime/shaders/*.glsl", "reference/*.py", "metrics/*.py",
         "groovebench/compare.py", "groovebench/judge_mask.py", "groovebench/techniques_pipeline.py",
         "groovebench/refcache.py", "groovebench/cluster.py")


class ClusterError(GroovebenchError, RuntimeError):
    """A cluster that cannot be reached or started."""


@dataclass(frozen=True)
class Job:
    """One task: a scene file's cases (``cases``: 'all' view x light pairs, or 'first': its first
    view under its first light) for ``techniques`` (registered names or
    ``realtime.registry.TechniqueSpec``: a name with parameters), images under ``out_dir``."""

    scene_file: str
    name: str
    techniques: tuple
    settings: Settings
    out_dir: str
    cases: str = "all"
    key: str = ""


def pipeline_code_hash() -> str:
    """SHA-256 of the sources a record depends on (``_CODE``)."""
    digest = hashlib.sha256()
    for pattern in _CODE:
        for path in sorted(_ROOT.glob(pattern)):
            digest.update(str(path.relative_to(_ROOT)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def job_key(scene, techniques, settings: Settings, cases: str, code: str) -> str:
    from groovebench.refcache import scene_content_hash

    from groovebench.techniques_pipeline import specs

    parts = {"scene": scene_content_hash(scene), "techniques": [t.label for t in specs(techniques)], "cases": cases,
             "settings": dataclasses.asdict(settings), "code": code}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def case_pairs(scene, cases: str) -> list[tuple]:
    if cases == "first":
        return [(scene.views[0], scene.lights[0])]
    return [(view, light) for view in scene.views for light in scene.lights]


# --------------------------------------------------------------------------- the worker side

_LOCK = threading.Lock()
_PROCESS: dict[str, object] = {}


def _init_process() -> None:
    """This process's Mitsuba variant, chosen once, on its first task (its GL context is
    ``realtime.gl.create_context``'s one, made on first use in the thread that runs tasks)."""
    from reference.variant import select_variant

    if "variant" not in _PROCESS:
        _PROCESS["variant"] = select_variant()


def compare_scene_file(job: Job) -> list[dict]:
    """Run in a worker: every case of ``job`` for every technique, judged
    (``techniques_pipeline.verdict``); returns the records (images written under ``out_dir``)."""
    from groovebench.techniques_pipeline import compare_techniques, prepare_techniques
    from groovebench.timing import time_records
    from scenes.loader import load_scene

    # one comparison at a time per process: the GL context and the cpu_lock state are the process's
    with _LOCK:
        start = time.perf_counter()
        scene = load_scene(job.scene_file)
        _init_process()
        # built with the scene file's [technique.NAME] parameters and the job's, as compare does
        prepared = prepare_techniques(scene, job.techniques)
        records = []
        for view, light in case_pairs(scene, job.cases):
            records += compare_techniques(scene, prepared, view, light, job.settings, Path(job.out_dir))
        time_records(scene, prepared, records, job.settings)  # the scene's timing stage
        for record in records:
            record["task_s"] = time.perf_counter() - start
            record["worker_pid"] = os.getpid()
        return records


def failing_record(job: Job, exc: BaseException | None, tb) -> dict:
    """The record of a task that failed ``TASK_RETRIES + 1`` times: the scene, ``passed`` False,
    the error in ``failures``, ``error`` and ``traceback``."""
    text = f"{type(exc).__name__}: {exc}" if exc is not None else "the task was lost"
    from groovebench.techniques_pipeline import specs

    return {"scene": job.name, "scene_file": job.scene_file, "technique": ",".join(t.label for t in specs(job.techniques)),
            "view": None, "light": None, "mode": job.settings.mode, "passed": False, "judged_pixels": 0,
            "failures": [f"task failed {TASK_RETRIES + 1} times: {text}"], "task_error": text,
            "traceback": "".join(traceback.format_tb(tb)) if tb is not None else None}


# --------------------------------------------------------------------------- the client side

def connect(address: str | None, workers: int | None = None):
    """A Dask client: of the scheduler at ``address`` (``tcp://host:8786``), or of a new
    ``LocalCluster`` of ``workers`` processes (default: one per core) of one thread each."""
    from distributed import Client, LocalCluster

    try:
        if address:
            return Client(address, timeout="30s")
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
        return Client(cluster)
    except OSError as exc:  # a scheduler that does not answer: distributed raises OSError (TimeoutError)
        raise ClusterError(f"cluster {address or 'local'}: cannot connect ({exc})") from exc


def close(client) -> None:
    cluster = client.cluster
    client.close()
    if cluster is not None and not isinstance(cluster, str):
        cluster.close()


def record_path(out_dir: Path, name: str) -> Path:
    from reports._atomic import inside

    return inside(out_dir, RECORDS, f"{name}.json")


#: An earlier run's record file read at most this far (a scene's records are a few KB each): a
#: larger one is not this run's and is done again, not read into memory (a link to a 3 GiB file
#: was a MemoryError, exit 3).
MAX_DONE_BYTES = 16 * 2**20


def read_done(out_dir: Path, job: Job) -> list[dict] | None:
    """The records of ``job`` written by an earlier run with the same key and no task failure, else None."""
    path = record_path(out_dir, job.name)
    try:
        if not path.is_file():  # a FIFO would block the read; a folder or a dangling link holds nothing
            return None
        with open(path, "rb") as fp:
            raw = fp.read(MAX_DONE_BYTES + 1)
        if len(raw) > MAX_DONE_BYTES:
            return None
        data = json.loads(raw.decode("utf-8"))
    except (OSError, ValueError, RecursionError):  # RecursionError: nested thousands deep
        return None
    if not isinstance(data, dict) or data.get("job_key") != job.key:
        return None
    records = data.get("records")
    if not isinstance(records, list) or any(not isinstance(r, dict) or "task_error" in r for r in records):
        return None
    return records


def write_done(out_dir: Path, job: Job, records: list[dict]) -> Path:
    from reports.results import write_json

    path = record_path(out_dir, job.name)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_json(path, {"job_key": job.key, "scene_file": job.scene_file, "records": records})


def run_jobs(client, jobs: list[Job], on_records, task=compare_scene_file, retries: int = TASK_RETRIES) -> dict:
    """Submit every job, call ``on_records(job, records)`` as each finishes (a failure as its
    ``failing_record``), in the order they finish. Returns timing facts: ``wall_s``, ``tasks``,
    ``failed``, and per task its ``task_s`` inside the worker and ``round_trip_s`` from
    submission to its result on the client (the difference, less queueing, is the scheduler's)."""
    from distributed import as_completed

    start = time.perf_counter()
    futures = {}
    for job in jobs:
        future = client.submit(task, job, key=f"groovebench-{job.name}-{job.key[:16]}", retries=retries, pure=False)
        futures[future] = job
    failed = 0
    for future in as_completed(futures):
        job = futures.pop(future)
        if future.status == "finished":
            records = future.result()
        else:
            failed += 1
            exc = future.exception()
            records = [failing_record(job, exc, future.traceback())]
        on_records(job, records)
        future.release()
    return {"wall_s": time.perf_counter() - start, "tasks": len(jobs), "failed": failed}


def scheduler_overhead(client, n: int = 200) -> dict:
    """The scheduler's cost per task, measured with ``n`` no-op tasks submitted at once: the wall
    time per task from submission to the last result (ms), over all workers."""
    from distributed import wait

    client.submit(_noop, -1, pure=False).result()  # connections warm
    start = time.perf_counter()
    futures = client.map(_noop, range(n), pure=False)
    wait(futures)
    wall = time.perf_counter() - start
    return {"noop_tasks": n, "wall_s": wall, "per_task_ms": 1000 * wall / n,
            "workers": len(client.scheduler_info()["workers"])}


def _noop(i: int) -> int:
    return i
