"""Harness.time_frames' warm-up on a GPU (realtime/harness.py, GPU_WARMUP_S): the first key's
warm-up lasts the floor whatever the warm-up count, and exactly ``frames`` frames are timed per
key. The GPU branch is run here on a stand-in context whose timer query reports a fixed time."""

from __future__ import annotations

import time
from types import SimpleNamespace

import realtime.harness as harness_module
from realtime.harness import Harness


class _Query:
    elapsed = 2_000_000  # ns: 2 ms a frame

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def _stand_in(software: bool):
    ctx = SimpleNamespace(query=lambda time: _Query(), finish=lambda: None)
    return SimpleNamespace(software=software, ctx=ctx, framebuffer=lambda w, h, timing: None,
                           timing_method="stand-in", renderer="stand-in", _last_timed=None, gpu_warmups=0)


def test_on_a_gpu_the_first_key_warms_up_for_the_floor_even_at_warmup_0(monkeypatch):
    monkeypatch.setattr(harness_module, "GPU_WARMUP_S", 0.05)
    drawn = {"a": [], "b": []}
    draws = {key: (lambda w, h, fbo, key=key: drawn[key].append(time.perf_counter())) for key in drawn}
    start = time.perf_counter()
    times = Harness.time_frames(_stand_in(software=False), draws, 8, 8, warmup=0, frames=3)
    assert [len(times[k].samples_ms) for k in draws] == [3, 3]
    assert all(ms == 2.0 for k in draws for ms in times[k].samples_ms)
    # the first key's untimed frames fill the floor; its three timed ones come after it
    assert drawn["a"][-3] - start >= 0.05 and len(drawn["a"]) > 3
    # the second key follows a warm GPU: its warm-up count alone (0)
    assert len(drawn["b"]) == 3


def test_in_software_the_warm_up_is_its_count_capped_and_no_floor(monkeypatch):
    monkeypatch.setattr(harness_module, "GPU_WARMUP_S", 10.0)
    for asked, paid in ((0, 0), (1, 1), (5, harness_module.SOFTWARE_WARMUP_FRAMES)):
        drawn = []
        start = time.perf_counter()
        times = Harness.time_frames(_stand_in(software=True), {"a": lambda w, h, fbo: drawn.append(1)}, 8, 8,
                                    warmup=asked, frames=4)
        assert len(drawn) == paid + 4 and len(times["a"].samples_ms) == 4
        assert time.perf_counter() - start < 5.0
