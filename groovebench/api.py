"""The Python API: a comparison without the command line, for a notebook or another test suite.

    import groovebench
    records = groovebench.compare_scene("scenes/catalogue/v_groove.toml", techniques=("grooves", "pom"),
                                        size=(96, 72), frames=0)
    [(r["technique"], r["view"], r["rel_rmse"], r["passed"]) for r in records]

Each record is the dict ``groovebench compare`` writes into ``results.json`` (its keys:
docs/accuracy.md); ``passed`` is True/False for the method under test and None (not judged)
for a peer. The CLI's ``compare`` runs the same code (``groovebench.comparison_run``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any, Callable, Iterable

#: A result record: the figures and facts of one comparison (one technique, view, light, mode).
Record = dict[str, Any]


def compare_scene(path, techniques: Iterable = ("grooves",), size: tuple[int, int] | None = None,
                  frames: int = 0, mode: str = "center", spp: int = 64, k: int = 4, out=None,
                  progress: Callable[[str], None] | None = None) -> list[Record]:
    """Compare every view under every light of the scene file ``path`` for each of ``techniques``
    (registered names, ``"NAME:KEY=VALUE"`` strings or ``realtime.registry.TechniqueSpec``s) at
    ``size`` (width, height; default the scene's), in ``mode`` ("center", or "area" with ``spp``
    reference samples and ``k`` x ``k`` real-time samples a pixel). ``frames``: frames timed per
    view in the timing stage (0, the default: accuracy alone, the records say "not timed").
    ``out``: the folder of the report and images (default: a temporary folder, removed
    afterwards). Bad input raises ``scenes.errors.GroovebenchError`` (the CLI's exit 2) before
    anything is written."""
    from groovebench.compare import Settings
    from groovebench.comparison_run import run_comparisons
    from groovebench.techniques_pipeline import prepare_techniques
    from realtime.techniques import TechniqueSpec, parse_spec
    from scenes.loader import load_scene

    specs = [t if isinstance(t, TechniqueSpec) else parse_spec(str(t)) for t in techniques]
    settings = Settings(mode=mode, size=None if size is None else tuple(size), spp=spp, k=k, timing_frames=frames)
    scene = load_scene(path)
    prepared = [prepare_techniques(scene, specs)]
    if out is not None:
        return run_comparisons([scene], prepared, settings, Path(out), "groovebench.compare_scene", progress)
    with tempfile.TemporaryDirectory(prefix="groovebench-") as tmp:
        return run_comparisons([scene], prepared, settings, Path(tmp), "groovebench.compare_scene", progress)
