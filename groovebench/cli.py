"""``groovebench`` command line.

    groovebench compare SCENE.toml [SCENE.toml ...] [--mode center|area] [--size WxH] [--out DIR]
                        [--spp N] [--k K] [--frames N]
    groovebench bench SCENE.toml [SCENE.toml ...] [--size WxH] [--out DIR] [--spp N] [--frames N]
                      [--warmup N] [--no-reference]
    groovebench costs [--out DIR] [--size WxH] [--max-total N] [--csg-budget S | --no-csg]
    groovebench baselines update [SCENE.toml ...] [--baseline-dir DIR]

Every scene file is read and validated before anything is rendered or written, so a bad file
stops the run with its file, field and problem, exit status 2, and no output.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from groovebench.fuzz import add_fuzz_parser
from scenes.loader import SceneError, check_unique_names, load_scene


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 320x240, got {text!r}") from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"width and height must be positive, got {text!r}")
    return w, h


def _command(argv) -> str:
    return "groovebench " + " ".join(shlex.quote(a) for a in argv)


def _count(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value
    return parse


def _scales(text: str) -> tuple[float, ...]:
    try:
        scales = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not all(s > 0 for s in scales) or len(set(scales)) < 2:
        raise argparse.ArgumentTypeError(f"expected at least two distinct positive scales (a slope needs two), got {text!r}")
    return scales


def _square(text: str) -> int:
    value = _count(1)(text)
    if round(value ** 0.5) ** 2 != value:
        raise argparse.ArgumentTypeError(f"must be a square number (stratified samples), got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="groovebench", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    compare = sub.add_parser("compare", help="render scenes on both sides, compare, write a report")
    compare.add_argument("scenes", nargs="+", type=Path, metavar="SCENE.toml")
    compare.add_argument("--mode", choices=("center", "area"), default="center")
    compare.add_argument("--size", type=_size, default=None, metavar="WxH", help="override the scenes' resolution")
    compare.add_argument("--out", type=Path, default=Path("out/compare"), metavar="DIR")
    compare.add_argument("--spp", type=_square, default=64, help="reference samples per pixel in area mode (a square)")
    compare.add_argument("--k", type=_count(1), default=4, help="real-time k x k samples per pixel in area mode")
    compare.add_argument("--frames", type=_count(1), default=30, help="timed frames per view (after 5 warm-up frames)")
    bench = sub.add_parser("bench", help="frame times (groove vs plain shader), reference and CSG times")
    bench.add_argument("scenes", nargs="+", type=Path, metavar="SCENE.toml")
    bench.add_argument("--size", type=_size, default=(1920, 1080), metavar="WxH")
    bench.add_argument("--out", type=Path, default=Path("out/bench"), metavar="DIR")
    bench.add_argument("--spp", type=_square, default=16, help="reference samples per pixel for the area-mode time")
    bench.add_argument("--frames", type=_count(1), default=100, help="timed frames (median reported)")
    bench.add_argument("--warmup", type=_count(0), default=10, help="untimed frames first")
    bench.add_argument("--no-reference", action="store_true", help="time only the real-time side")
    costs = sub.add_parser("costs", help="cost curves: frame time, memory and CSG time against groove counts")
    costs.add_argument("--out", type=Path, default=Path("out/costs"), metavar="DIR")
    costs.add_argument("--size", type=_size, default=(512, 512), metavar="WxH")
    costs.add_argument("--frames", type=_count(1), default=30)
    costs.add_argument("--warmup", type=_count(0), default=5)
    costs.add_argument("--max-total", type=_count(10), default=10000, help="largest random scene (10, 100, ... up to this)")
    costs.add_argument("--csg-budget", type=float, default=300.0, metavar="S",
                       help="stop building CSG meshes once one takes over a tenth of this")
    costs.add_argument("--no-csg", action="store_true", help="time only the real-time side")
    reproduce = sub.add_parser("reproduce", help="the paper's Figures 8-11 and Table 1: montages, table1.md/json")
    reproduce.add_argument("--out", type=Path, default=Path("out/paper"), metavar="DIR")
    reproduce.add_argument("--only", default=None, metavar="GLOB", help="scenes of scenes/paper whose name matches, e.g. 'fig09*'")
    reproduce.add_argument("--size", type=_size, default=None, metavar="WxH", help="override the scenes' image size")
    reproduce.add_argument("--fps-size", type=_size, default=(1920, 1080), metavar="WxH", help="where frames are timed")
    reproduce.add_argument("--frames", type=_count(1), default=30,
                           help="timed frames per panel, at least (more rounds until 200 ms are timed; median reported)")
    reproduce.add_argument("--warmup", type=_count(0), default=5)
    reproduce.add_argument("--gpu-table", type=Path, default=None, metavar="table1.json",
                           help="a table1.json measured on a GPU: its FPS fill the GPU column")
    sweep = sub.add_parser("sweep", help="the method's error on a curved surface against groove depth / radius, plotted")
    sweep.add_argument("scene", type=Path, metavar="SCENE.toml")
    sweep.add_argument("--out", type=Path, default=Path("out/sweep"), metavar="DIR")
    sweep.add_argument("--view", default=None, help="the scene's view to sweep (default: its first)")
    sweep.add_argument("--size", type=_size, default=None, metavar="WxH", help="override the view's image size")
    sweep.add_argument("--scales", type=_scales, default=(1.0, 0.5, 0.25, 0.125),
                       help="profile depth scales, comma-separated: at least two distinct, all positive")
    base = sub.add_parser("baselines", help="the committed baselines that tests judge regressions against")
    base_sub = base.add_subparsers(dest="baselines_command", required=True)
    update = base_sub.add_parser("update", help="render every view x light of the scenes and write their baselines")
    update.add_argument("scenes", nargs="*", type=Path, metavar="SCENE.toml",
                        help="default: every scene of scenes/catalogue")
    update.add_argument("--baseline-dir", type=Path, default=None, metavar="DIR", help="default: baselines/ of the repository")
    add_fuzz_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    argv = argv if argv is not None else sys.argv[1:]
    if args.command == "fuzz":
        return args.run(args, _command(argv))
    if args.command == "baselines":
        return _baselines(args, argv)
    if args.command == "costs":
        from groovebench.costs import TOTALS, run_costs

        totals = tuple(n for n in TOTALS if n <= args.max_total)
        page = run_costs(args.out, args.frames, args.warmup, args.size, None if args.no_csg else args.csg_budget,
                         totals, command=_command(argv))
        print(f"cost curves: {page}")
        return 0
    if args.command == "reproduce":
        return _reproduce(args, argv)
    if args.command == "sweep":
        from groovebench.sweep import run_sweep

        try:
            scene = load_scene(args.scene)
            run_sweep(scene, args.out, args.scales, args.view, args.size, _command(argv),
                      progress=lambda line: print(line, file=sys.stderr, flush=True))
        except (SceneError, KeyError, ValueError) as exc:
            print(f"groovebench: error: {exc}", file=sys.stderr)
            return 2
        print((args.out / "sweep.md").read_text())
        return 0
    try:
        scenes = [load_scene(path) for path in args.scenes]
        check_unique_names(scenes)  # outputs are named after the scenes
    except SceneError as exc:
        print(f"groovebench: error: {exc}", file=sys.stderr)
        return 2
    if args.command == "bench":
        from groovebench.bench import run_bench
        from realtime.packing import PackingError

        try:
            page = run_bench(scenes, args.size, args.spp, args.frames, args.warmup, args.out,
                             _command(argv), not args.no_reference)
        except PackingError as exc:
            print(f"groovebench: error: {exc}", file=sys.stderr)
            return 2
        print(page.read_text())
        return 0
    return _compare(args, scenes, argv)


def _reproduce(args, argv) -> int:
    from groovebench.reproduce import ReproduceError, run_reproduce
    from realtime.packing import PackingError
    from reference.csg import CsgError

    try:
        result = run_reproduce(args.out, args.only, args.size, args.fps_size, args.frames, args.warmup,
                               args.gpu_table, _command(argv),
                               progress=lambda line: print(line, file=sys.stderr, flush=True))
    except (SceneError, PackingError, ReproduceError, CsgError) as exc:
        print(f"groovebench: error: {exc}", file=sys.stderr)
        return 2
    print((args.out / "table1.md").read_text())
    return 0 if all(r["passed"] for r in result["records"]) else 1


def _baselines(args, argv) -> int:
    from groovebench import baselines
    from realtime.packing import PackingError

    files = args.scenes or sorted((baselines.ROOT / "scenes" / "catalogue").glob("*.toml"))
    folder = args.baseline_dir or baselines.DEFAULT_DIR
    start = time.perf_counter()

    def progress(record):
        print(f"{record['scene']} {baselines.entry_key(record)}: rel_rmse {record['rel_rmse']:.3g} "
              f"overhead {record['overhead_ratio']:.3g}x ({time.perf_counter() - start:.0f} s)", file=sys.stderr, flush=True)

    try:
        written = baselines.update_from_scene_files(files, folder, _command(argv),
                                                    progress)
    except (SceneError, PackingError, ValueError) as exc:
        print(f"groovebench: error: {exc}", file=sys.stderr)
        return 2
    for path in written:
        print(f"wrote {path} and {path.with_suffix('.provenance.json').name}")
    return 0


def _compare(args, scenes, argv) -> int:
    from groovebench.compare import Settings, check_record, compare_view
    from realtime.groove_shader import GrooveShader
    from realtime.packing import PackingError
    from reports.html import write_html_report
    from reports.results import write_json
    from reports.table import format_table

    settings = Settings(mode=args.mode, size=args.size, spp=args.spp, k=args.k, timing_frames=args.frames)
    technique = GrooveShader()
    try:
        prepared = [technique.prepare(scene) for scene in scenes]
    except PackingError as exc:
        print(f"groovebench: error: {exc}", file=sys.stderr)
        return 2
    total = sum(len(s.views) * len(s.lights) for s in scenes)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    command = _command(argv)
    # An earlier report in this folder would point at images this run overwrites: it goes first,
    # and the report is rewritten (atomically) after every comparison, so an interrupted run
    # leaves a consistent report of what it finished.
    for stale in (out / "results.json", out / "index.html"):
        stale.unlink(missing_ok=True)
    records, done, start = [], 0, time.perf_counter()
    for scene, ready in zip(scenes, prepared):
        for view in scene.views:
            for light in scene.lights:
                t0 = time.perf_counter()
                record = compare_view(scene, ready, view, light, settings, out)
                record["failures"] = check_record(scene, record)
                record["passed"] = not record["failures"]
                records.append(record)
                write_json(out / "results.json", records)
                write_html_report(records, out, title="Groovebench comparison", command=command)
                done += 1
                agreement = "" if record["facet_agreement"] is None else \
                    f" facets {100 * record['facet_agreement']:.2f}% shadows {100 * record['shadow_agreement']:.2f}%"
                print(f"[{done}/{total}] {scene.name} {view.name} {light.name} {settings.mode}: "
                      f"rel_rmse {record['rel_rmse']:.2e}{agreement} "
                      f"frame {record['frame_ms']:.2f} ms ({time.perf_counter() - t0:.1f} s)",
                      file=sys.stderr, flush=True)
    page = out / "index.html"
    print(format_table(records))
    print(f"{len(records)} comparisons in {time.perf_counter() - start:.0f} s; report: {page}; records: {out / 'results.json'}")
    return 0 if all(r["passed"] for r in records) else 1


if __name__ == "__main__":
    sys.exit(main())
