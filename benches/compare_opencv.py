#!/usr/bin/env python3
"""wheelleg against OpenCV on the thesis's terrain pipeline, same frames, same process.

The OpenCV pipeline is what a user would otherwise write (single thread, ``cv2.setNumThreads(1)``):

1. ``cv2.meanStdDev`` on the ground window (the bottom sixth of the rows),
2. ``cv2.inRange`` + ``cv2.reduce`` for the per-row horizon counts (Figure 7's criterion),
3. ``cv2.threshold`` for the landmarks below the horizon,
4. ``cv2.connectedComponentsWithStats`` with connectivity 8 (area, bounding box, centroid;
   wheelleg also gives each region's mean grey level, which OpenCV does not).

Before timing anything the script ASSERTS that both give the same horizon and the same regions
(area, bounding box, centroid) on every frame. Timings are interleaved (wheelleg, OpenCV,
wheelleg, ...) and reported as medians, with the ratio OpenCV / wheelleg. Also timed: the
labelling alone (``cv2.connectedComponents``, no statistics) against wheelleg's components
with a label image, on the pipeline's masks and on worst-case masks (50% random noise, a
one-pixel checkerboard), and one read of the frame (``cv2.sumElems``). "wheelleg with labels"
is ``process`` plus ``labels(out=buffer)``: the label image in a numpy array, as OpenCV's.

The synthetic frames are the criterion benches' (``terrain_frame`` of ``benches/lib.rs``:
seed 1, 8 frames of a short drive). ``--overhead`` measures what the binding adds per call:
``Pipeline._process_ns`` is ``process`` that also returns the time of the Rust call, timed
inside the binding, so the Python-side time of the same call minus it is the call overhead
(argument checks, the zero-copy frame import, the report). It does so with the frames hot
(replayed alone, as criterion does) and right after OpenCV's pipeline on the same frame (as in
the main table, where OpenCV's label images push the frame out of the caches).

Where the frame comes from: in the main table each frame's calls go wheelleg, OpenCV, wheelleg
with labels, ``cv2.sumElems``, so wheelleg's call is the first touch of its frame since the
previous pass over the frames, about 8 frames of OpenCV's and wheelleg's label images earlier
(some 15 MB each at 1280x720): more than the L3, so the frame, its page tables and the
pipeline's own scratch come from memory, behind caches full of dirty lines. That is the
criterion group ``pipeline_dirty`` (64 MiB written before each call), not ``pipeline_cold``
(8 MiB written: the frame stays in L3). The same holds for ``--overhead`` at 1280x720 and up,
for both columns: its "hot" pass over the frames comes after the previous pass's OpenCV calls.

    python benches/compare_opencv.py                 # synthetic frames at the bench sizes
    python benches/compare_opencv.py --images DIR    # also every image in DIR (as grey)
    python benches/compare_opencv.py --smoke         # CI: small frames, agreement only
    python benches/compare_opencv.py --worst         # worst-case masks only, more passes
    python benches/compare_opencv.py --overhead      # per-call cost of the binding
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import statistics
import sys
import time

import numpy as np

try:
    import cv2
except ImportError:  # pragma: no cover - exercised only without OpenCV
    sys.exit("compare_opencv.py needs OpenCV: pip install opencv-python-headless")

import wheelleg

SIZES = [(200, 150), (320, 240), (640, 480), (1280, 720), (1920, 1080)]
SMOKE_SIZES = [(64, 48), (200, 150)]
MU1, MU2 = 0.5, 0.8


def ground_rows(height: int) -> int:
    """The default ground window: the bottom sixth of the rows, at least one."""
    return max(1, height // 6)


def darker_bounds(mean: float, std: float) -> tuple[int, int] | None:
    """Integer bounds of Figure 7's ``A_g (1 - mu2) < p < A_g - s_g`` for ``cv2.inRange``."""
    lo, hi = mean * (1.0 - MU2), mean - std
    first = max(0, math.floor(lo) + 1)
    last = min(255, math.ceil(hi) - 1)
    return (first, last) if first <= last else None


def opencv_pipeline(frame: np.ndarray) -> tuple[int | None, tuple]:
    """The thesis's pipeline in OpenCV: horizon row and (n, stats, centroids) of the landmarks."""
    h, w = frame.shape
    mean, std = cv2.meanStdDev(frame[h - ground_rows(h) :, :])
    mean, std = float(mean[0, 0]), float(std[0, 0])
    min_count = max(1, min(w, math.ceil(MU1 * w)))
    horizon = None
    bounds = darker_bounds(mean, std)
    if bounds is not None:
        inside = cv2.inRange(frame, bounds[0], bounds[1])
        counts = cv2.reduce(inside, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[:, 0] // 255
        rows = np.flatnonzero(counts >= min_count)
        horizon = int(rows[-1]) if rows.size else None
    # Landmarks: p <= mu2 * A_g (THRESH_BINARY_INV keeps p <= floor(t), the same for integers).
    _, mask = cv2.threshold(frame, MU2 * mean, 255, cv2.THRESH_BINARY_INV)
    if horizon is not None:
        mask[: horizon + 1, :] = 0
    n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    return horizon, (n, stats, centroids), mask


def opencv_regions(n: int, stats: np.ndarray, centroids: np.ndarray) -> list[tuple]:
    """OpenCV's regions (label 0 is the background) as sortable tuples."""
    out = []
    for i in range(1, n):
        x, y, bw, bh, area = (int(v) for v in stats[i])
        cx, cy = centroids[i]
        out.append((area, x, y, x + bw - 1, y + bh - 1, round(cx, 6), round(cy, 6)))
    return sorted(out)


def wheelleg_regions(regions) -> list[tuple]:
    """wheelleg's region table as the same sortable tuples."""
    cols = zip(
        regions.area,
        regions.x0,
        regions.y0,
        regions.x1,
        regions.y1,
        regions.cx,
        regions.cy,
        strict=True,
    )
    return sorted(
        (int(a), int(x0), int(y0), int(x1), int(y1), round(float(cx), 6), round(float(cy), 6))
        for a, x0, y0, x1, y1, cx, cy in cols
    )


def assert_agree(name: str, frame: np.ndarray, pipeline) -> None:
    """Both pipelines find the same horizon, landmark mask and regions on ``frame``."""
    report = pipeline.process(frame, 0.0)
    horizon, (n, stats, centroids), mask = opencv_pipeline(frame)
    ours = report.horizon.row if report.horizon is not None else None
    assert ours == horizon, f"{name}: horizon wheelleg {ours} != OpenCV {horizon}"
    assert report.landmark_pixels == int(np.count_nonzero(mask)), f"{name}: landmark pixels"
    theirs = opencv_regions(n, stats, centroids)
    mine = wheelleg_regions(report.regions)
    assert mine == theirs, f"{name}: {len(mine)} regions vs OpenCV's {len(theirs)}"
    ours_mask = pipeline.landmark_mask()
    assert ours_mask is not None, f"{name}: no mask"
    assert np.array_equal(ours_mask, mask), f"{name}: mask differs"
    # Labelling alone: the same partition (labels may be numbered differently).
    count, cv_labels = cv2.connectedComponents(mask, connectivity=8)
    regions, labels = wheelleg.connected_components(mask, frame, labels=True)
    assert len(regions) == count - 1, f"{name}: labelling found {len(regions)} vs {count - 1}"
    pairs = np.unique(np.stack([labels.ravel(), cv_labels.ravel().astype(np.uint32)]), axis=1)
    assert pairs.shape[1] == count, f"{name}: the label images are not the same partition"


def median_us(samples: list[int]) -> float:
    return statistics.median(samples) / 1000.0


def timed(fn, out: list[int], inside: list[int] | None = None) -> None:
    """Appends the nanoseconds of ``fn()`` to ``out``; with ``inside``, ``fn`` returns
    ``(result, ns)`` (``Pipeline._process_ns``) and the ns are appended there."""
    t0 = time.perf_counter_ns()
    r = fn()
    out.append(time.perf_counter_ns() - t0)
    if inside is not None:
        inside.append(r[1])


def interleave(
    cases: dict, frames: list, reps: int, inside: tuple[str, ...] = ()
) -> dict[str, float]:
    """Median microseconds per call of each case, calls interleaved frame by frame. For the
    cases named in ``inside`` (which return ``(result, ns)``) also ``{name}_inside``: the
    median of the ns timed inside the binding."""
    samples: dict[str, list[int]] = {k: [] for k in cases}
    within: dict[str, list[int]] = {k: [] for k in inside}
    t = 0.0
    for _ in range(reps):
        for f in frames:
            t += 0.1
            for k, fn in cases.items():
                timed(lambda fn=fn, f=f, t=t: fn(f, t), samples[k], within.get(k))
    res = {k: median_us(v) for k, v in samples.items()}
    res.update({f"{k}_inside": median_us(v) for k, v in within.items()})
    return res


def worst_masks(w: int, h: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    noise = np.where(rng.random((h, w)) < 0.5, 255, 0).astype(np.uint8)
    yy, xx = np.indices((h, w))
    board = np.where((xx + yy) % 2 == 0, 255, 0).astype(np.uint8)
    return {"noise50": noise, "checkerboard": board}


def compare(name: str, frames: list[np.ndarray], reps: int, timing: bool) -> list[str]:
    """Checks agreement on ``frames`` and, when ``timing``, returns table rows."""
    pipeline = wheelleg.Pipeline()
    labelled = wheelleg.Pipeline(want_labels=True)
    for i, f in enumerate(frames):
        assert_agree(f"{name} frame {i}", f, pipeline)
    if not timing:
        return []
    h, w = frames[0].shape
    masks = [opencv_pipeline(f)[2] for f in frames]
    pairs = list(zip(frames, masks, strict=True))
    buffer = np.empty((h, w), dtype=np.uint32)
    res = interleave(
        {
            "wheelleg": lambda f, t: pipeline._process_ns(f, t),
            "opencv": lambda f, t: opencv_pipeline(f),
            "wheelleg_labels": lambda f, t: (
                labelled.process(f, t),
                labelled.labels(out=buffer),
            ),
            "read": lambda f, t: cv2.sumElems(f),
        },
        frames,
        reps,
        inside=("wheelleg",),
    )
    lab = interleave(
        {
            "cc_labels": lambda p, t: wheelleg.connected_components(p[1], p[0], labels=True),
            "cv_cc": lambda p, t: cv2.connectedComponents(p[1], connectivity=8),
        },
        pairs,
        reps,
    )
    rows = [
        f"| {name} | {res['wheelleg']:.1f} | {res['wheelleg_inside']:.1f} | {res['opencv']:.1f} | "
        f"{res['opencv'] / res['wheelleg']:.1f}x | {res['wheelleg_labels']:.1f} | "
        f"{lab['cc_labels']:.1f} | {lab['cv_cc']:.1f} | {res['read']:.1f} |"
    ]
    for kind, mask in worst_masks(w, h).items():
        grey = frames[0]
        regions, _labels = wheelleg.connected_components(mask, grey, labels=True)
        count, _ = cv2.connectedComponents(mask, connectivity=8)
        assert len(regions) == count - 1, f"{name} {kind}: {len(regions)} vs {count - 1}"
        wl = interleave(
            {
                "wheelleg": lambda m, t, grey=grey: wheelleg.connected_components(m, grey),
                "wheelleg_labels": lambda m, t, grey=grey: wheelleg.connected_components(
                    m, grey, labels=True
                ),
                "cv": lambda m, t: cv2.connectedComponents(m, connectivity=8),
                "cv_stats": lambda m, t: cv2.connectedComponentsWithStats(m, connectivity=8),
            },
            [mask],
            max(5, reps // 2),
        )
        rows.append(
            f"| {name} {kind} | stats {wl['wheelleg']:.1f} | | stats {wl['cv_stats']:.1f} | "
            f"{wl['cv_stats'] / wl['wheelleg']:.1f}x | labels {wl['wheelleg_labels']:.1f} | | "
            f"{wl['cv']:.1f} | |"
        )
    return rows


def worst_table(w: int, h: int, reps: int) -> list[str]:
    """Worst-case masks: wheelleg's components (statistics, with and without labels) against
    OpenCV's labelling, after checking both find the same number of regions and the same
    partition."""
    grey = synthetic(w, h, 1)[0]
    rows = []
    for kind, mask in worst_masks(w, h).items():
        regions, labels = wheelleg.connected_components(mask, grey, labels=True)
        count, cv_labels = cv2.connectedComponents(mask, connectivity=8)
        assert len(regions) == count - 1, f"{w}x{h} {kind}: {len(regions)} vs {count - 1}"
        pairs = np.unique(np.stack([labels.ravel(), cv_labels.ravel()]), axis=1)
        assert pairs.shape[1] == count, f"{w}x{h} {kind}: the label images differ"
        r = interleave(
            {
                "wl": lambda m, t: wheelleg.connected_components(m, grey),
                "wl_labels": lambda m, t: wheelleg.connected_components(m, grey, labels=True),
                "cv": lambda m, t: cv2.connectedComponents(m, connectivity=8),
                "cv_stats": lambda m, t: cv2.connectedComponentsWithStats(m, connectivity=8),
            },
            [mask] * 3,
            reps,
        )
        rows.append(
            f"| {w}x{h} {kind} | {r['wl']:.0f} | {r['wl_labels']:.0f} | {r['cv']:.0f} | "
            f"{r['cv_stats']:.0f} | {r['cv'] / r['wl']:.1f}x | {r['cv'] / r['wl_labels']:.1f}x |"
        )
    return rows


def synthetic(w: int, h: int, n: int) -> list[np.ndarray]:
    """The criterion benches' frames: ``terrain_frame(w, h, 0.02 * i, i)`` of ``benches/lib.rs``
    (``SceneParams::new``, seed 1)."""
    scene = wheelleg.synth_scene(w, h, seed=1)
    return [np.ascontiguousarray(scene.render(0.02 * i, i)) for i in range(n)]


def overhead_row(w: int, h: int, frames: list[np.ndarray], reps: int) -> str:
    """What the binding adds per ``Pipeline.process`` call, frames hot and after OpenCV, and
    the label image into numpy, fresh (``labels()``) or into a reused buffer (``out=``)."""
    hot, cold = wheelleg.Pipeline(), wheelleg.Pipeline()
    labelled = wheelleg.Pipeline(want_labels=True)
    buffer = np.empty((h, w), dtype=np.uint32)
    keys = ("hot", "hot_in", "cold", "cold_in", "process", "fresh", "into")
    s: dict[str, list[int]] = {k: [] for k in keys}
    t = 0.0
    for rep in range(reps):
        for f in frames:  # the pipeline alone, frames replayed back to back (as criterion)
            t += 0.1
            timed(lambda f=f, t=t: hot._process_ns(f, t), s["hot"], s["hot_in"])
        for f in frames:  # each call right after OpenCV's pipeline on the frame
            opencv_pipeline(f)
            timed(lambda f=f, t=t: cold._process_ns(f, t), s["cold"], s["cold_in"])
            timed(lambda f=f, t=t: labelled.process(f, t), s["process"])
            # the two label copies in turn first (the first reads the labels from closer)
            for k in ("fresh", "into") if rep % 2 == 0 else ("into", "fresh"):
                timed(labelled.labels if k == "fresh" else lambda: labelled.labels(buffer), s[k])
            t += 0.1
    over = {
        k: median_us([a - b for a, b in zip(s[k], s[f"{k}_in"], strict=True)])
        for k in ("hot", "cold")
    }
    m = {k: median_us(v) for k, v in s.items()}
    return (
        f"| {w}x{h} | {m['hot']:.1f} | {m['hot_in']:.1f} | {over['hot']:.2f} | "
        f"{m['cold']:.1f} | {m['cold_in']:.1f} | {over['cold']:.2f} | {m['process']:.1f} | "
        f"{m['fresh']:.1f} | {m['into']:.1f} |"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=pathlib.Path, help="a folder of real images (read as grey)")
    ap.add_argument("--smoke", action="store_true", help="small frames, agreement only")
    ap.add_argument("--reps", type=int, default=200, help="passes over the frames per size")
    ap.add_argument("--frames", type=int, default=8, help="synthetic frames per size")
    ap.add_argument("--worst", action="store_true", help="worst-case masks only")
    ap.add_argument("--overhead", action="store_true", help="the binding's per-call cost only")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if args.overhead:
        print(f"load average {os.getloadavg()[0]:.2f}; medians in us")
        print(
            "| frame | hot: Python call | hot: Rust inside | hot: overhead | "
            "after OpenCV: Python call | after OpenCV: Rust inside | after OpenCV: overhead | "
            "process (want_labels) | labels() | labels(out=) |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|")
        for w, h in SIZES:
            frames = synthetic(w, h, args.frames)
            row = overhead_row(w, h, frames, args.reps // 2 if w < 1000 else args.reps // 8)
            print(row, flush=True)
        print(f"load average {os.getloadavg()[0]:.2f}")
        return 0
    if args.worst:
        print(
            f"OpenCV {cv2.__version__}, one thread; medians in us; "
            f"load average {os.getloadavg()[0]:.2f}"
        )
        print(
            "| mask | wheelleg stats | wheelleg stats + labels | cv2.connectedComponents | "
            "cv2 ...WithStats | ratio (stats) | ratio (labels) |"
        )
        print("|---|---|---|---|---|---|---|")
        for w, h in SIZES:
            for row in worst_table(w, h, 40 if w < 1000 else 15):
                print(row, flush=True)
        return 0
    timing = not args.smoke
    load = os.getloadavg()[0]
    rows: list[str] = []
    images = 0
    sizes = SMOKE_SIZES if args.smoke else SIZES
    for w, h in sizes:
        frames = synthetic(w, h, 3 if args.smoke else args.frames)
        rows += compare(f"{w}x{h}", frames, args.reps, timing)
    if args.images:
        exts = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm"}
        paths = sorted(p for p in args.images.rglob("*") if p.suffix.lower() in exts)
        for p in paths:
            img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
            if img is None:
                continue
            images += 1
            label = f"{p.parent.name}/{p.name} {img.shape[1]}x{img.shape[0]}"
            rows += compare(label, [img], max(10, args.reps // 4), timing)
    if args.smoke:
        print(
            f"compare_opencv: wheelleg and OpenCV agree on {len(sizes)} sizes"
            + (f" and {images} images" if args.images else "")
        )
        return 0
    print(
        f"OpenCV {cv2.__version__}, numpy {np.__version__}, one thread; medians in us; "
        f"load average {load:.2f}"
    )
    print(
        "| frame | wheelleg pipeline | (Rust inside) | OpenCV pipeline | ratio | "
        "wheelleg with labels | wheelleg labelling | cv2.connectedComponents | "
        "read (cv2.sumElems) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(r)
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
