"""The digital twin from Python: run the closed loop without hardware and draw what happened.

The twin itself is Rust (``wheelleg._native``: :class:`SimConfig`, :class:`ClosedLoop`,
:func:`run_sim`, :func:`run_experiment`), re-exported here. This module adds the outputs of
``wheelleg sim`` and ``wheelleg experiment``: the annotated camera view as a GIF, the thesis's
four-panel figure at the moment of detection, a plot of position and mode over time with the
truly stuck intervals shaded, and the experiment's figure.

>>> from wheelleg.sim import ClosedLoop, SimConfig
>>> config = SimConfig("solid-then-dune", duration_s=3.0)
>>> with ClosedLoop(config) as loop:
...     first = loop.step()
...     result = loop.finish()
>>> first.mode, result.end_reason
('driving', 'time limit')

A long run need not hold its timeline: ``SimConfig(keep_frames=1000)`` keeps the latest 1000
frame records (``keep_frames=0`` none), ``ClosedLoop(config, stream="run.jsonl")`` writes every
record to a JSON Lines file as the run goes, and ``ClosedLoop.counters`` / ``SimResult.counters``
count every frame (judged or dropped), verdict, action and event whatever is kept; the metrics
are the same as those of a run that keeps everything.

Pillow (for the GIF) and matplotlib (for the figures) are imported only when needed
(``pip install 'wheelleg[plot]'``; matplotlib brings Pillow).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from wheelleg._native import (
    ClosedLoop,
    Detection,
    ExperimentResult,
    SimConfig,
    SimFrame,
    SimResult,
    landmark_display,
    run_experiment,
    run_sim,
)

if TYPE_CHECKING:  # pragma: no cover
    from PIL import Image

__all__ = [
    "DETECTION_NAME",
    "GIF_NAME",
    "MODE_COLOURS",
    "PLOT_NAME",
    "TIMELINE_CSV_NAME",
    "VERDICT_RGB",
    "ClosedLoop",
    "DemoOutputs",
    "Detection",
    "ExperimentResult",
    "Recording",
    "SimConfig",
    "SimFrame",
    "SimResult",
    "annotate_frame",
    "banner_height",
    "detection_figure",
    "experiment_figure",
    "record",
    "run_demo",
    "run_experiment",
    "run_sim",
    "steady_grey",
    "timeline_plot",
    "write_gif",
    "write_timeline_csv",
]

#: File names ``wheelleg sim --out DIR`` writes.
GIF_NAME = "sim.gif"
DETECTION_NAME = "sim_detection.png"
PLOT_NAME = "sim_timeline.png"
TIMELINE_CSV_NAME = "sim_timeline.csv"

#: RGB colours of the controller's modes (plots and the GIF's banner).
MODE_COLOURS: dict[str, tuple[int, int, int]] = {
    "idle": (150, 150, 150),
    "driving": (46, 160, 67),
    "stopping_wheels": (230, 150, 30),
    "deploying": (60, 110, 220),
    "stepping": (70, 120, 255),
    "retracting": (120, 160, 240),
    "gave_up": (200, 40, 40),
    "halted": (90, 90, 90),
}

#: RGB colours of the verdicts.
VERDICT_RGB: dict[str, tuple[int, int, int]] = {
    "moving": (60, 200, 60),
    "stuck": (235, 50, 50),
    "unknown": (235, 200, 0),
}

_HORIZON_RGB = (0, 160, 255)
_BOX_RGB = (255, 220, 0)

# The GIF's palette: 64 grey levels (the sensor noise of one or two levels quantised away, so the
# frames compress), then the annotation colours.
_GREYS = 64
_COLOURS: list[tuple[int, int, int]] = [
    _HORIZON_RGB,
    _BOX_RGB,
    (0, 0, 0),
    (255, 255, 255),
    *VERDICT_RGB.values(),
    *MODE_COLOURS.values(),
]


def _palette() -> list[int]:
    flat: list[int] = []
    for i in range(_GREYS):
        level = round(i * 255 / (_GREYS - 1))
        flat += [level, level, level]
    for colour in _COLOURS:
        flat += list(colour)
    flat += [0, 0, 0] * (256 - _GREYS - len(_COLOURS))
    return flat


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # pragma: no cover - Pillow < 10.1 has one bitmap size
        return ImageFont.load_default()


def steady_grey(previous: np.ndarray | None, grey: np.ndarray, tolerance: int) -> np.ndarray:
    """``grey`` with every pixel within ``tolerance`` grey levels of ``previous`` kept at its
    previous value: sensor noise no longer changes the picture from frame to frame (so a GIF
    stores only what changed), while anything that really moves still does."""
    if previous is None or tolerance <= 0 or previous.shape != grey.shape:
        return np.array(grey, dtype=np.uint8, copy=True)
    diff = np.abs(grey.astype(np.int16) - previous.astype(np.int16))
    return np.where(diff <= tolerance, previous, grey).astype(np.uint8)


def banner_height(scale: int) -> int:
    """Height in pixels of the text banner :func:`annotate_frame` puts above the view."""
    return 2 * max(11, 6 * scale + 1) + 2


def annotate_frame(
    frame: SimFrame, *, scale: int = 2, grey: np.ndarray | None = None
) -> Image.Image:
    """The camera view of a ``SimFrame`` (stepped with ``with_frame=True``) as a palette image,
    ``scale`` times its size, with the horizon line and the landmark boxes, under a banner
    (:func:`banner_height` pixels) with the time, the mode, the verdict, the true position and
    the deployments. ``grey`` replaces the
    frame's pixels (e.g. by :func:`steady_grey`)."""
    from PIL import Image, ImageDraw

    if grey is None:
        grey = frame.frame
    if grey is None:
        raise ValueError("this SimFrame has no image: step with ClosedLoop.step(with_frame=True)")
    if scale < 1:
        raise ValueError(f"scale must be >= 1, got {scale}")
    height, width = grey.shape
    # A banner of two text lines above the view, so that nothing of the view is hidden.
    line = max(11, 6 * scale + 1)
    banner = banner_height(scale)
    indices = (grey.astype(np.uint16) * (_GREYS - 1) + 127) // 255
    view = Image.fromarray(indices.astype(np.uint8), mode="P")
    if scale != 1:
        view = view.resize((width * scale, height * scale), Image.Resampling.NEAREST)

    def colour(rgb: tuple[int, int, int]) -> int:
        return _GREYS + _COLOURS.index(rgb)

    image = Image.new("P", (width * scale, height * scale + banner), colour((0, 0, 0)))
    image.putpalette(_palette())
    image.paste(view, (0, banner))
    draw = ImageDraw.Draw(image)
    if frame.horizon is not None:
        y = banner + round((frame.horizon.row + 0.5) * scale)
        draw.line([(0, y), (width * scale - 1, y)], fill=colour(_HORIZON_RGB), width=1)
    regions = frame.regions
    if regions is not None and len(regions):
        for x0, y0, x1, y1 in zip(regions.x0, regions.y0, regions.x1, regions.y1, strict=True):
            draw.rectangle(
                [
                    int(x0) * scale,
                    banner + int(y0) * scale,
                    (int(x1) + 1) * scale - 1,
                    banner + (int(y1) + 1) * scale - 1,
                ],
                outline=colour(_BOX_RGB),
            )
    font = _font(max(9, 5 * scale + 1))
    kind = frame.verdict.kind
    white = colour((255, 255, 255))
    draw.text((3, 1), f"t={frame.time:6.1f}s", fill=white, font=font)
    draw.text(
        (int(width * scale * 0.30), 1),
        frame.mode.upper(),
        fill=colour(MODE_COLOURS[frame.mode]),
        font=font,
    )
    draw.text(
        (int(width * scale * 0.72), 1), kind.upper(), fill=colour(VERDICT_RGB[kind]), font=font
    )
    second = f"x={frame.x:5.2f} m  legs deployed {frame.deployments}x"
    if frame.truly_stuck:
        second += "  (truly stuck)"
    draw.text((3, line + 1), second, fill=white, font=font)
    return image


def write_gif(images: Sequence[Image.Image], path: str | os.PathLike[str], *, fps: float) -> None:
    """Write ``images`` as an animated GIF playing at ``fps`` frames per second, looping."""
    if not images:
        raise ValueError("no images to write")
    duration_ms = max(20, round(1000.0 / fps))
    first, *rest = images
    first.save(
        os.fspath(path),
        format="GIF",
        save_all=True,
        append_images=rest,
        duration=duration_ms,
        loop=0,
        optimize=True,  # unchanged pixels become transparent: small deltas
        disposal=1,
    )


@dataclass
class Recording:
    """A closed-loop run stepped from Python: its result, the frames it printed as changes,
    and the annotated images kept for the GIF."""

    result: SimResult
    changes: list[SimFrame] = field(default_factory=list)
    images: list[Image.Image] = field(default_factory=list)


def _key(frame: SimFrame) -> tuple[str, str, int]:
    return frame.mode, frame.verdict.kind, frame.deployments


def record(
    config: SimConfig,
    *,
    gif_every: int = 2,
    scale: int = 2,
    steady: int = 6,
    on_change: Callable[[SimFrame], None] | None = None,
) -> Recording:
    """Run the closed loop of ``config`` to its end, calling ``on_change`` with each frame at
    which the mode, the verdict or the deployments changed (as ``SimResult.changes()``), and
    keeping every ``gif_every``-th camera frame annotated (``gif_every=0``: none), its sensor
    noise steadied by :func:`steady_grey` with ``steady`` grey levels (0: as rendered)."""
    if gif_every < 0:
        raise ValueError(f"gif_every must be >= 0, got {gif_every}")
    images: list[Image.Image] = []
    shown: np.ndarray | None = None
    changes: list[SimFrame] = []
    last: tuple[str, str, int] | None = None
    index = 0
    with ClosedLoop(config) as loop:
        while True:
            keep = gif_every > 0 and index % gif_every == 0
            # The first frame is judged when the loop is made (time 0); each step judges one.
            frame = loop.latest(with_frame=keep) if index == 0 else loop.step(with_frame=keep)
            if frame is None:
                break
            if keep and frame.frame is not None:
                shown = steady_grey(shown, frame.frame, steady)
                images.append(annotate_frame(frame, scale=scale, grey=shown))
            if _key(frame) != last:
                last = _key(frame)
                changes.append(frame)
                if on_change is not None:
                    on_change(frame)
            index += 1
        result = loop.finish()
    return Recording(result=result, changes=changes, images=images)


def detection_figure(
    detection: Detection, path: str | os.PathLike[str], *, title: str | None = None
) -> None:
    """The thesis's four-panel figure (Figure 8) of the frame of the first Stuck verdict."""
    from wheelleg.figures import four_panel

    frame = np.ascontiguousarray(detection.frame)
    horizon = None if detection.horizon is None else detection.horizon.row
    display = landmark_display(frame, detection.signature, horizon)
    four_panel(frame, frame, horizon, display, path, title=title)


def _intervals(result: SimResult) -> list[tuple[float, float]]:
    end = float(result.metrics["time_s"])
    return [
        (float(iv["start"]), float(end if iv["end"] is None else iv["end"]))
        for iv in result.stuck_intervals
    ]


def timeline_plot(
    result: SimResult,
    path: str | os.PathLike[str],
    *,
    zones: Iterable[dict[str, Any]] = (),
    dpi: int = 100,
) -> None:
    """A PNG of the true position over time with the truly stuck intervals shaded red, the
    dunes and obstacles of ``zones`` (``SimConfig.zones``) as bands of position, and the mode
    as a coloured strip below, with the first Stuck verdict and each deployment marked."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    columns = result.timeline
    time = np.asarray(columns["time"])
    x = np.asarray(columns["x"])
    modes: list[str] = list(columns["mode"])
    fig = Figure(figsize=(9.0, 5.0), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax, strip = fig.subplots(2, 1, sharex=True, height_ratios=(5, 1))
    for zone in zones:
        if zone.get("stalls_wheels"):
            ax.axhspan(zone["start"], zone["end"], color="#d8b26e", alpha=0.35, lw=0)
    for start, end in _intervals(result):
        ax.axvspan(start, end, color="#e04040", alpha=0.22, lw=0)
        strip.axvspan(start, end, color="#e04040", alpha=0.22, lw=0)
    ax.plot(time, x, color="black", lw=1.4)
    deployment_times = [
        e["time"]
        for e in result.events
        if e["kind"] == "transition" and e["to"] == "stopping_wheels"
    ]
    for t in deployment_times:
        ax.axvline(t, color="#3060c0", lw=0.8, ls="--")
    if result.detection is not None:
        ax.plot([result.detection.time], [result.detection.x], "v", color="#e04040", ms=8)
    ax.set_ylabel("true position x (m)")
    ax.set_title(
        f"{result.course}, {result.gait} gait: {result.metrics['deployments']} deployment(s), "
        f"ended: {result.end_reason}"
    )
    handles = [
        Patch(color="#e04040", alpha=0.3, label="truly stuck"),
        Patch(color="#d8b26e", alpha=0.5, label="dune / obstacle"),
    ]
    ax.legend(handles=handles, loc="upper left", fontsize=8)
    ax.grid(True, alpha=0.3)
    # The mode strip: one coloured span per run of equal modes.
    start = 0
    seen: set[str] = set()
    for i in range(1, len(modes) + 1):
        if i == len(modes) or modes[i] != modes[start]:
            mode = modes[start]
            t0 = time[start]
            t1 = time[i] if i < len(modes) else time[-1]
            rgb = tuple(c / 255 for c in MODE_COLOURS.get(mode, (0, 0, 0)))
            strip.axvspan(t0, t1, color=rgb, lw=0, label=None if mode in seen else mode)
            seen.add(mode)
            start = i
    strip.set_yticks([])
    strip.set_ylabel("mode")
    strip.set_xlabel("simulated time (s)")
    strip.legend(loc="upper center", bbox_to_anchor=(0.5, -0.9), ncol=6, fontsize=8)
    fig.savefig(os.fspath(path), format="png")


def write_timeline_csv(result: SimResult, path: str | os.PathLike[str]) -> None:
    """The timeline as CSV: one row per camera frame."""
    columns = result.timeline
    names = [
        "time",
        "mode",
        "verdict",
        "x",
        "speed",
        "truly_stuck",
        "legs_deployed",
        "deployments",
    ]
    with open(path, "w", newline="", encoding="utf-8") as f:
        table = csv.writer(f)
        table.writerow(names)
        for i in range(len(result)):
            table.writerow(
                [
                    f"{columns['time'][i]:.3f}",
                    columns["mode"][i],
                    columns["verdict"][i],
                    f"{columns['x'][i]:.4f}",
                    f"{columns['speed'][i]:.4f}",
                    int(columns["truly_stuck"][i]),
                    int(columns["legs_deployed"][i]),
                    int(columns["deployments"][i]),
                ]
            )


@dataclass
class DemoOutputs:
    """What :func:`run_demo` wrote, and the run."""

    result: SimResult
    changes: list[SimFrame]
    gif: Path | None
    detection: Path | None
    plot: Path
    csv: Path


def run_demo(
    config: SimConfig,
    out_dir: str | os.PathLike[str],
    *,
    gif_every: int = 2,
    scale: int = 2,
    speed: float = 2.0,
    stream: TextIO | None = None,
) -> DemoOutputs:
    """Run the closed loop of ``config``, print its changes to ``stream`` as they happen, and
    write the GIF (unless ``gif_every=0``; it plays ``speed`` times faster than simulated
    time), the four-panel figure at the first Stuck verdict (when there was one), the position
    plot and the timeline CSV into ``out_dir``."""
    if not (speed > 0 and np.isfinite(speed)):
        raise ValueError(f"speed must be a positive number, got {speed}")
    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)

    def show(frame: SimFrame) -> None:
        if stream is not None:
            print(str(frame), file=stream)
            stream.flush()

    rec = record(config, gif_every=gif_every, scale=scale, on_change=show)
    gif: Path | None = None
    if rec.images:
        gif = folder / GIF_NAME
        write_gif(rec.images, gif, fps=speed * config.fps / max(1, gif_every))
    detection: Path | None = None
    if rec.result.detection is not None:
        detection = folder / DETECTION_NAME
        d = rec.result.detection
        detection_figure(
            d,
            detection,
            title=f"first Stuck verdict: t={d.time:.1f} s, x={d.x:.3f} m "
            f"({config.course}, {config.gait})",
        )
    plot = folder / PLOT_NAME
    timeline_plot(rec.result, plot, zones=config.zones)
    table = folder / TIMELINE_CSV_NAME
    write_timeline_csv(rec.result, table)
    return DemoOutputs(
        result=rec.result, changes=rec.changes, gif=gif, detection=detection, plot=plot, csv=table
    )


def experiment_figure(
    result: ExperimentResult, path: str | os.PathLike[str], *, dpi: int = 100
) -> None:
    """A PNG of the experiment: mean deployments and mean detection latency per terrain and
    light, one bar per gait."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = result.rows
    gaits = list(dict.fromkeys(r["gait"] for r in rows))
    cells = list(dict.fromkeys((r["terrain"], r["lighting_percent"]) for r in rows))

    def mean(values: list[float]) -> float:
        return float(np.mean(values)) if values else float("nan")

    fig = Figure(figsize=(10.0, 6.5), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1, sharex=True)
    positions = np.arange(len(cells))
    width = 0.8 / max(1, len(gaits))
    for g, gait in enumerate(gaits):
        deployments, latency = [], []
        for terrain, light in cells:
            trials = [
                r
                for r in rows
                if r["gait"] == gait and r["terrain"] == terrain and r["lighting_percent"] == light
            ]
            deployments.append(mean([float(r["deployments"]) for r in trials]))
            latency.append(
                mean(
                    [
                        float(r["detection_latency_mean_s"])
                        for r in trials
                        if r["detection_latency_mean_s"] is not None
                    ]
                )
            )
        offset = positions + (g - (len(gaits) - 1) / 2) * width
        axes[0].bar(offset, deployments, width, label=gait)
        axes[1].bar(offset, latency, width, label=gait)
    axes[0].set_ylabel("mean leg deployments")
    axes[0].set_title("The thesis's experiment in the twin (Tables 3 and 4)")
    axes[1].set_ylabel("mean detection latency (s)")
    axes[1].set_xticks(positions, [f"{t}\n{light} %" for t, light in cells], fontsize=8)
    for ax in axes:
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    fig.savefig(os.fspath(path), format="png")
