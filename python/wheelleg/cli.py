"""The ``wheelleg`` command line: ``analyze``, ``watch``, ``drive``, ``bench``, and the digital
twin's ``sim`` and ``experiment``.

Exit codes: 0 success; 1 a run-time failure (a device error, an image that could not be read);
2 a usage or input error (bad arguments, a bad configuration); 130 interrupted (Ctrl-C).
User errors are printed as one ``wheelleg: error: ...`` line, never as a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import importlib.metadata
import json
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from wheelleg._native import (
    ConfigError,
    DeviceError,
    FrameError,
    FrameReport,
    Pipeline,
    WheellegError,
    resize_area,
    synth_scene,
)
from wheelleg.progress import ProgressBar, is_terminal
from wheelleg.sources import FrameSource, _quiet_opencv, gray_of, open_source, read_image
from wheelleg.text import verdict_reason

__all__ = ["THESIS_TABLE_2", "build_parser", "main"]

#: The thesis's Table 2: frame rate (fps) of its Java pipeline at three resolutions.
THESIS_TABLE_2: dict[tuple[int, int], float] = {(200, 150): 16.6, (320, 240): 10.5, (640, 480): 7.0}

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


def _size(text: str) -> tuple[int, int]:
    """Parse ``WxH`` (e.g. ``200x150``)."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 200x150, got {text!r}")
    width, height = int(parts[0]), int(parts[1])
    if width <= 0 or height <= 0:
        raise argparse.ArgumentTypeError(f"the size must be positive, got {text!r}")
    return width, height


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {text!r}")
    return value


def _name_list(text: str) -> list[str]:
    """Parse ``a,b,c`` (commas, no empty names)."""
    names = [part.strip() for part in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected names separated by commas, got {text!r}")
    return names


#: The filters of ``--denoise`` (``wheelleg.denoise``'s kinds).
DENOISE_FILTERS = ("off", "box3", "gauss3", "median3", "gauss5")


def _add_denoise_option(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    parser.add_argument(
        "--denoise",
        nargs="?",
        const="box3",
        default="off",
        choices=DENOISE_FILTERS,
        metavar="FILTER",
        help="filter the frames whose ground window is noisy (low light) before the pixel "
        "tests: --denoise alone is the measured rule, a 3x3 box; or gauss3, median3, gauss5 "
        "(default off: the thesis)",
    )


def _add_vision_options(parser: argparse.ArgumentParser) -> None:
    """Options of the vision stages shared by ``analyze`` and ``watch``."""
    group = parser.add_argument_group("vision parameters (thesis defaults)")
    group.add_argument("--size", type=_size, help="resize frames to WxH first (thesis: 200x150)")
    group.add_argument("--mu1", type=float, default=0.5, help="horizon row fraction (default 0.5)")
    group.add_argument(
        "--mu2",
        type=float,
        default=0.8,
        help="dark-pixel threshold, a fraction of the ground's mean grey: horizon and landmark "
        "pixels are darker than mu2 times it (default 0.8)",
    )
    group.add_argument(
        "--criterion",
        choices=("darker", "differs"),
        default="darker",
        help="horizon pixel criterion (default darker: thesis Figure 7)",
    )
    group.add_argument("--beta", type=int, default=5, help="region growing tolerance (default 5)")
    _add_denoise_option(group)


def _add_detector_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("immobility detector (thesis defaults)")
    group.add_argument("--tau", type=float, default=5.0, help="seconds compared (default 5)")
    group.add_argument("--alpha", type=float, default=2.0, help="ground mean change (default 2)")


class _HelpFormatter(argparse.HelpFormatter):
    """argparse's help layout, but a path such as ``crates/rover-hal/...`` is not broken at its
    hyphens."""

    def _split_lines(self, text: str, width: int) -> list[str]:
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


def version() -> str:
    """The installed distribution's version (the package metadata), else the module's."""
    try:
        return importlib.metadata.version("wheelleg")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - run from a source tree
        from wheelleg import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``wheelleg`` command."""
    parser = argparse.ArgumentParser(
        prog="wheelleg",
        description="A wheel-legged rover that sees for itself that it is stuck.",
        formatter_class=_HelpFormatter,
    )
    parser.add_argument(
        "--version", action="version", version=f"%(prog)s {version()}", help="print the version"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    analyze = sub.add_parser(
        "analyze",
        help="four-panel figure (thesis Figure 8) and numbers for still images",
        description="For each image: DIR/<name>_fig8.png and one JSON line of its numbers on "
        "stdout and in DIR/analysis.jsonl.",
    )
    analyze.add_argument("images", nargs="+", metavar="IMAGE", help="image files")
    analyze.add_argument("--out", required=True, metavar="DIR", help="output folder")
    analyze.add_argument(
        "--max-regions",
        type=_non_negative_int,
        default=50,
        metavar="N",
        help="list the N largest landmark regions (default 50; region_count counts all)",
    )
    _add_vision_options(analyze)

    watch = sub.add_parser(
        "watch",
        help="run the pipeline and the detector over a video, a camera or a folder",
        description="Prints the verdict timeline (each change of verdict). SOURCE is a camera "
        "index (0), a video file, a stream URL or a folder of images.",
    )
    watch.add_argument(
        "source",
        metavar="SOURCE",
        help="a camera index (0), a video file, a stream URL or a folder of images",
    )
    watch.add_argument(
        "--fps", type=_positive_float, help="frame rate for timestamps (folders: default 10)"
    )
    watch.add_argument("--out", metavar="DIR", help="write annotated.mp4 (or PNGs) and reports.csv")
    watch.add_argument("--max-frames", type=_positive_int, help="stop after N frames")
    watch.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="a progress bar on stderr when the length is known (default: only when stderr is "
        "a terminal)",
    )
    _add_vision_options(watch)
    _add_detector_options(watch)

    drive = sub.add_parser(
        "drive",
        help="the closed loop on the rover: camera -> verdict -> wheels or legs",
        description="Runs the rover from a TOML configuration. Ctrl-C stops the motors and "
        "leaves the legs in the safe pose.",
    )
    drive.add_argument(
        "--config",
        required=True,
        metavar="ROVER.TOML",
        help="the rover configuration (start from crates/rover-hal/examples/rover.toml in the "
        "repository: every key is commented)",
    )
    drive.add_argument(
        "--dry-run", action="store_true", help="print the commands instead of sending them"
    )
    drive.add_argument(
        "--camera", default="0", metavar="SOURCE", help="camera index, video file or URL (0)"
    )
    drive.add_argument("--fps", type=_positive_float, help="frame rate for timestamps")
    drive.add_argument("--max-frames", type=_positive_int, help="stop after N frames")
    drive.add_argument(
        "--realtime",
        action="store_true",
        help="replay a recording at its own pace (a camera is real time anyway)",
    )
    _add_denoise_option(drive)

    bench = sub.add_parser(
        "bench",
        help="the pipeline's frame rate at the thesis's resolutions",
        description="Frame rate of Pipeline.process on synthetic frames beside the thesis's "
        "Table 2.",
    )
    bench.add_argument("--frames", type=_positive_int, default=200, help="frames per size (200)")
    bench.add_argument("--size", type=_size, action="append", help="a size to measure (repeatable)")
    bench.add_argument("--json", action="store_true", help="one JSON line per size instead")

    sim = sub.add_parser(
        "sim",
        help="the closed loop in the digital twin: no hardware needed",
        description="Runs the twin's closed loop (camera, vision, verdict, controller, drivers "
        "over emulated devices, physics), prints the timeline (one line per change of mode, "
        "verdict or deployments) and a summary, and writes to DIR: sim.gif (the annotated camera "
        "view), sim_detection.png (the four-panel figure at the first Stuck verdict), "
        "sim_timeline.png (position and mode over time, truly stuck intervals shaded) and "
        "sim_timeline.csv.",
    )
    sim.add_argument(
        "--course",
        default="solid-then-dune",
        metavar="NAME|FILE.toml",
        help="a built-in course (tile-obstacle, sand, solid-then-dune) or a course TOML file",
    )
    sim.add_argument("--gait", default="four-leg", help="six-leg, four-leg or ripple (four-leg)")
    sim.add_argument(
        "--light",
        default="100",
        metavar="PERCENT",
        help="lighting: 5, 50 or 100 percent, or glowstick, lamp, fluorescent (100)",
    )
    sim.add_argument("--seed", type=_non_negative_int, default=1, help="rocks and noise (1)")
    sim.add_argument("--featureless", action="store_true", help="terrain without features")
    sim.add_argument(
        "--duration", type=_positive_float, default=240.0, metavar="S", help="time limit (240 s)"
    )
    sim.add_argument("--fps", type=_positive_float, default=10.0, help="camera frame rate (10)")
    sim.add_argument("--size", type=_size, default=(200, 150), help="camera size WxH (200x150)")
    sim.add_argument("--out", default="out", metavar="DIR", help="output folder (out)")
    sim.add_argument(
        "--gif-every",
        type=_non_negative_int,
        default=2,
        metavar="N",
        help="every Nth camera frame goes into the GIF (2; 0: no GIF)",
    )
    sim.add_argument(
        "--scale", type=_positive_int, default=2, help="GIF pixels per camera pixel (2)"
    )
    sim.add_argument(
        "--gif-speed",
        type=_positive_float,
        default=2.0,
        metavar="X",
        help="the GIF plays X times faster than simulated time (2)",
    )

    experiment = sub.add_parser(
        "experiment",
        help="the thesis's experiment (Tables 3 and 4) in the digital twin",
        description="Runs terrains x lights x trials with each gait and writes DIR/experiment.csv,"
        " DIR/experiment.md (the thesis's columns plus detection latency, false stuck, missed "
        "stuck and unknown verdicts) and DIR/experiment.png; prints the markdown table.",
    )
    experiment.add_argument("--trials", type=_positive_int, default=4, help="trials per cell (4)")
    experiment.add_argument(
        "--terrains",
        type=_name_list,
        default=None,
        metavar="A,B",
        help="built-in courses (default: tile-obstacle,sand,solid-then-dune)",
    )
    experiment.add_argument(
        "--lights", type=_name_list, default=None, metavar="5,50", help="levels (5,50,100)"
    )
    experiment.add_argument(
        "--gaits",
        type=_name_list,
        default=["six-leg", "four-leg"],
        metavar="A,B",
        help="gaits to run, comma-separated: six-leg, four-leg, ripple (six-leg,four-leg)",
    )
    experiment.add_argument("--threads", type=_positive_int, default=2, help="worker threads (2)")
    experiment.add_argument(
        "--duration", type=_positive_float, default=180.0, metavar="S", help="per trial (180 s)"
    )
    experiment.add_argument("--seed", type=_non_negative_int, default=1, help="first seed (1)")
    experiment.add_argument("--out", default="out", metavar="DIR", help="output folder (out)")
    for command in sub.choices.values():
        command.formatter_class = _HelpFormatter
    return parser


# --- shared helpers ------------------------------------------------------------------------------


def _pipeline(args: argparse.Namespace, *, detector: bool, display: bool = False) -> Pipeline:
    options: dict[str, Any] = {
        "mu1": args.mu1,
        "mu2": args.mu2,
        "criterion": args.criterion,
        "beta": args.beta,
        "want_display": display,
        "denoise": args.denoise,
    }
    if detector:
        options["tau"] = args.tau
        options["alpha"] = args.alpha
    return Pipeline(**options)


def _prepare(image: np.ndarray, size: tuple[int, int] | None) -> np.ndarray:
    """The grey frame the pipeline sees: grey conversion, then the optional area resize."""
    gray = gray_of(image)
    if size is not None and (gray.shape[1], gray.shape[0]) != size:
        gray = resize_area(gray, size[0], size[1])
    return gray


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return str(value)


def _json_line(record: dict[str, Any]) -> str:
    return json.dumps(record, default=_json_default, allow_nan=False, separators=(",", ":"))


# --- analyze -------------------------------------------------------------------------------------


def _cmd_analyze(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from wheelleg.figures import four_panel

    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    used: set[str] = set()
    failures = 0
    pipeline = _pipeline(args, detector=False, display=True)  # bad parameters: exit 2
    with open(folder / "analysis.jsonl", "w", encoding="utf-8") as jsonl:
        for name in args.images:
            try:
                image = read_image(name)
                gray = _prepare(image, args.size)
                pipeline.reset_detector()  # each image on its own
                report = pipeline.process(gray, 0.0)
                display = pipeline.landmark_display()
                if display is None:  # pragma: no cover - want_display=True keeps it
                    raise WheellegError("the pipeline kept no landmark display")
            except (FrameError, ConfigError) as exc:
                print(f"wheelleg: error: {name}: {exc}", file=err)
                failures += 1
                continue
            stem = Path(name).stem or "image"
            figure_name = f"{stem}_fig8.png"
            n = 2
            while figure_name in used:
                figure_name = f"{stem}-{n}_fig8.png"
                n += 1
            used.add(figure_name)
            horizon = None if report.horizon is None else report.horizon.row
            four_panel(image, gray, horizon, display, folder / figure_name, title=Path(name).name)
            numbers = report.to_dict()
            for key in ("timestamp", "verdict"):  # meaningless for a single still image
                numbers.pop(key, None)
            regions = sorted(numbers.get("regions", []), key=lambda r: -r["area"])
            numbers["regions"] = regions[: args.max_regions]
            record = {
                "image": str(name),
                "figure": str(folder / figure_name),
                "width": int(gray.shape[1]),
                "height": int(gray.shape[0]),
                **numbers,
            }
            line = _json_line(record)
            print(line, file=out)
            jsonl.write(line + "\n")
    return EXIT_FAILURE if failures else EXIT_OK


# --- watch ---------------------------------------------------------------------------------------

CSV_COLUMNS = (
    "frame",
    "timestamp",
    "ground_mean",
    "ground_std",
    "horizon_row",
    "landmark_pixels",
    "regions",
    "verdict",
    "reason",
)


def report_row(index: int, report: FrameReport) -> list[Any]:
    """One CSV row (:data:`CSV_COLUMNS`) of a frame report."""
    horizon = "" if report.horizon is None else report.horizon.row
    return [
        index,
        f"{report.timestamp:.6f}",
        f"{report.signature.mean:.4f}",
        f"{report.signature.std:.4f}",
        horizon,
        report.landmark_pixels,
        len(report.regions),
        report.verdict.kind,
        verdict_reason(report.verdict),
    ]


class _AnnotatedOutput:
    """The annotated video of ``watch --out``: mp4 through OpenCV, or PNGs without the codec."""

    def __init__(self, folder: Path, fps: float, err: TextIO) -> None:
        self.folder = folder
        self.fps = fps
        self.err = err
        self.writer: Any = None
        self.png_folder: Path | None = None
        self.count = 0

    def write(self, frame: np.ndarray) -> None:
        import cv2

        if self.writer is None and self.png_folder is None:
            height, width = frame.shape[:2]
            path = self.folder / "annotated.mp4"
            writer = cv2.VideoWriter(
                str(path), cv2.VideoWriter.fourcc(*"mp4v"), self.fps, (width, height)
            )
            if writer.isOpened():
                self.writer = writer
            else:
                writer.release()
                path.unlink(missing_ok=True)
                self.png_folder = self.folder / "annotated"
                self.png_folder.mkdir(exist_ok=True)
                print(
                    f"wheelleg: no mp4 codec; writing PNG frames to {self.png_folder}",
                    file=self.err,
                )
        if self.writer is not None:
            self.writer.write(frame)
        elif self.png_folder is not None:
            cv2.imwrite(str(self.png_folder / f"frame_{self.count:06d}.png"), frame)
        self.count += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
            self.writer = None


def _timeline_line(timestamp: float, kind: str, reason: str) -> str:
    return f"{timestamp:9.2f} s  {kind}" + (f"  ({reason})" if reason else "")


def _watch_loop(
    args: argparse.Namespace,
    pipeline: Pipeline,
    source: FrameSource,
    bar: ProgressBar,
    table: Any,
    video: _AnnotatedOutput | None,
    out: TextIO,
) -> tuple[dict[str, int], int, float, float]:
    """The frames of ``watch``: verdicts counted, timeline printed, CSV and video written."""
    from wheelleg.figures import annotate

    counts: dict[str, int] = {}
    last_kind: str | None = None
    frames = 0
    first_stamp = last_stamp = 0.0
    print(f"verdict timeline of {source.name}:", file=out)
    for index, frame in enumerate(source):
        if args.max_frames is not None and index >= args.max_frames:
            break
        frames += 1
        gray = _prepare(frame.image, args.size)
        report = pipeline.process(gray, frame.timestamp)
        kind = report.verdict.kind
        counts[kind] = counts.get(kind, 0) + 1
        if index == 0:
            first_stamp = frame.timestamp
        last_stamp = frame.timestamp
        if kind != last_kind:
            bar.clear()
            print(_timeline_line(frame.timestamp, kind, verdict_reason(report.verdict)), file=out)
            out.flush()
            last_kind = kind
        if table is not None:
            table.writerow(report_row(index, report))
        if video is not None:
            scale = (frame.image.shape[1] / gray.shape[1], frame.image.shape[0] / gray.shape[0])
            video.write(annotate(frame.image, report, scale=scale))
        bar.update()
    return counts, frames, first_stamp, last_stamp


def _cmd_watch(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    pipeline = _pipeline(args, detector=True)
    with contextlib.ExitStack() as stack:
        source = stack.enter_context(open_source(args.source, fps=args.fps))
        folder: Path | None = None
        video: _AnnotatedOutput | None = None
        table: Any = None
        if args.out:
            folder = Path(args.out)
            folder.mkdir(parents=True, exist_ok=True)
            video = _AnnotatedOutput(folder, source.fps or 10.0, err)
            stack.callback(video.close)
            csv_file = stack.enter_context(
                open(folder / "reports.csv", "w", newline="", encoding="utf-8")
            )
            table = csv.writer(csv_file)
            table.writerow(CSV_COLUMNS)
        total = source.length
        if args.max_frames is not None and total is not None:
            total = min(total, args.max_frames)
        shown = is_terminal(err) if args.progress is None else args.progress
        bar = stack.enter_context(ProgressBar(total if shown else None, stream=err, label="watch"))
        counts, frames, first_stamp, last_stamp = _watch_loop(
            args, pipeline, source, bar, table, video, out
        )
    if frames == 0:
        print(f"wheelleg: error: {source.name} gave no frames", file=err)
        return EXIT_FAILURE
    summary = ", ".join(f"{kind} {counts[kind]}" for kind in sorted(counts))
    print(
        f"{frames} frames over {last_stamp - first_stamp:.2f} s: {summary}",
        file=out,
    )
    if folder is not None and video is not None:
        where = video.png_folder if video.png_folder is not None else folder / "annotated.mp4"
        print(f"wrote {where} and {folder / 'reports.csv'}", file=out)
    return EXIT_OK


# --- bench ---------------------------------------------------------------------------------------


def measure_fps(width: int, height: int, frames: int, *, variants: int = 8) -> float:
    """Frames per second of ``Pipeline.process`` on synthetic ``width`` x ``height`` frames."""
    scene = synth_scene(width, height, seed=7)
    inputs = [scene.render(float(i), i) for i in range(variants)]
    pipeline = Pipeline()
    for i in range(min(3, frames)):
        pipeline.process(inputs[i % variants], i * 0.1)
    start = time.perf_counter()
    for i in range(frames):
        pipeline.process(inputs[i % variants], 1.0 + i * 0.1)
    elapsed = time.perf_counter() - start
    return frames / elapsed if elapsed > 0 else float("inf")


def _cmd_bench(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    sizes = args.size or list(THESIS_TABLE_2)
    if not args.json:
        print(
            "Pipeline.process on synthetic frames (thesis Table 2: its Java on a 2009 laptop)",
            file=out,
        )
        print(f"{'resolution':>10}  {'ms/frame':>9}  {'fps':>9}  {'thesis fps':>10}", file=out)
    for width, height in sizes:
        fps = measure_fps(width, height, args.frames)
        thesis = THESIS_TABLE_2.get((width, height))
        if args.json:
            record = {
                "width": width,
                "height": height,
                "frames": args.frames,
                "fps": round(fps, 2),
                "thesis_fps": thesis,
            }
            print(_json_line(record), file=out)
        else:
            shown = "-" if thesis is None else f"{thesis:.1f}"
            print(
                f"{f'{width}x{height}':>10}  {1000.0 / fps:9.3f}  {fps:9.1f}  {shown:>10}", file=out
            )
    return EXIT_OK


# --- drive ---------------------------------------------------------------------------------------


def _cmd_drive(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from wheelleg.driver import run_drive

    return run_drive(
        args.config,
        camera=args.camera,
        dry_run=args.dry_run,
        fps=args.fps,
        max_frames=args.max_frames,
        realtime=args.realtime,
        denoise=args.denoise,
        out=out,
        err=err,
    )


# --- sim and experiment (the digital twin) -------------------------------------------------------


def _sim_config(args: argparse.Namespace) -> Any:
    from wheelleg.sim import SimConfig

    options: dict[str, Any] = {
        "gait": args.gait,
        "lighting": args.light,
        "featureless": args.featureless,
        "seed": args.seed,
        "width": args.size[0],
        "height": args.size[1],
        "fps": args.fps,
        "duration_s": args.duration,
    }
    course = str(args.course)
    if course.endswith(".toml"):
        text = Path(course).read_text(encoding="utf-8")  # OSError: exit 1
        return SimConfig(course_toml=text, **options)
    return SimConfig(course, **options)


def _cmd_sim(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from wheelleg.sim import run_demo

    config = _sim_config(args)
    print(
        f"course {config.course} ({config.course_description}), gait {config.gait}, "
        f"light {config.lighting_percent} %, {config.width}x{config.height} at {config.fps:g} fps, "
        f"seed {config.seed}",
        file=out,
    )
    print("\ntimeline:", file=out)
    options: dict[str, Any] = {
        "gif_every": args.gif_every,
        "scale": args.scale,
        "speed": args.gif_speed,
        "stream": out,
    }
    try:
        outputs = run_demo(config, args.out, **options)
    except DeviceError as exc:
        # An emulator missed its real-time reply deadline (a busy machine). Simulated time
        # waits for late replies, so the run again gives the same timeline.
        print(f"wheelleg: {exc}; running the simulation again", file=err)
        print("\ntimeline (again):", file=out)
        outputs = run_demo(config, args.out, **options)
    result = outputs.result
    print("\nevents:", file=out)
    for event in result.events:
        print(event["text"], file=out)
    print(f"\nsummary ({result.end_reason}):", file=out)
    print(result.summary(), file=out)
    simulated = float(result.metrics["time_s"])
    print(
        f"{simulated:.1f} s simulated in {result.wall_time_s:.2f} s of real time for the loop",
        file=out,
    )
    written = [p for p in (outputs.gif, outputs.detection, outputs.plot, outputs.csv) if p]
    print("\nwrote " + ", ".join(str(p) for p in written), file=out)
    if outputs.detection is None:
        print("no Stuck verdict: no four-panel figure", file=out)
    return EXIT_OK


def _cmd_experiment(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from wheelleg.sim import experiment_figure, run_experiment

    lights: list[int | str] | None = args.lights
    trials = args.trials
    result = run_experiment(
        trials,
        args.gaits,
        terrains=args.terrains,
        lights=lights,
        threads=args.threads,
        duration_s=args.duration,
        first_seed=args.seed,
    )
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "experiment.csv").write_text(result.to_csv(), encoding="utf-8")
    table = result.to_markdown()
    summary = result.summary_markdown()
    markdown = (
        "## The thesis's experiment in the digital twin\n\n"
        f"{len(result)} trials ({trials} per cell), simulated time, positions in metres. "
        "Latency: from the true onset of being stuck to the first Stuck verdict; false stuck: "
        "Stuck verdicts while truly moving; missed stuck: truly stuck intervals never detected "
        "in time; unknown: frames judged Unknown.\n\n"
        f"{table}\n### Summary per cell\n\n{summary}"
    )
    (folder / "experiment.md").write_text(markdown, encoding="utf-8")
    experiment_figure(result, folder / "experiment.png")
    print(table, file=out)
    print("### Summary per cell\n", file=out)
    print(summary, file=out)
    if result.retried:
        print(
            f"wheelleg: {result.retried} trial(s) run again after an emulator missed its "
            "real-time deadline",
            file=err,
        )
    print(
        f"{len(result)} trials in {result.wall_time_s:.1f} s of real time; wrote "
        f"{folder / 'experiment.csv'}, {folder / 'experiment.md'}, {folder / 'experiment.png'}",
        file=out,
    )
    return EXIT_OK


_COMMANDS = {
    "analyze": _cmd_analyze,
    "watch": _cmd_watch,
    "bench": _cmd_bench,
    "drive": _cmd_drive,
    "sim": _cmd_sim,
    "experiment": _cmd_experiment,
}


def main(
    argv: Sequence[str] | None = None, *, stdout: TextIO | None = None, stderr: TextIO | None = None
) -> int:
    """Run the ``wheelleg`` command with ``argv`` (default: ``sys.argv[1:]``); the exit code."""
    out = sys.stdout if stdout is None else stdout
    err = sys.stderr if stderr is None else stderr
    _quiet_opencv()  # before any command imports OpenCV: errors are one line on stderr
    parser = build_parser()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            args = parser.parse_args(None if argv is None else list(argv))
    except SystemExit as exc:  # argparse has printed the usage message
        return int(exc.code) if isinstance(exc.code, int) else EXIT_USAGE
    try:
        return _COMMANDS[args.command](args, out, err)
    except KeyboardInterrupt:
        print("wheelleg: interrupted", file=err)
        return EXIT_INTERRUPTED
    except (ConfigError, FrameError) as exc:
        print(f"wheelleg: error: {exc}", file=err)
        return EXIT_USAGE
    except DeviceError as exc:
        print(f"wheelleg: device error: {exc}", file=err)
        return EXIT_FAILURE
    except BrokenPipeError:  # pragma: no cover - e.g. `wheelleg watch ... | head`
        return EXIT_OK
    except (WheellegError, OSError) as exc:
        print(f"wheelleg: error: {exc}", file=err)
        return EXIT_FAILURE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
