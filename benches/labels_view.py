"""The label image from Python: ``labels_view()`` against ``labels(out=)`` and ``labels()``.

Three pipelines with ``want_labels=True`` get the same synthetic frames (those of the criterion
benches, as ``compare_opencv.py``), interleaved frame by frame and in a rotating order, and
each hands its label image to numpy in its own way:

- ``view``: ``labels_view()``, a read-only array over the frame's own buffer; the loop keeps
  the previous frame's view while it processes the next frame (the usual ``v = p.labels_view()``
  loop), so the pipeline paints into its second buffer;
- ``out``: ``labels(out=buffer)``, one caller's buffer reused from frame to frame (a copy);
- ``fresh``: ``labels()``, a new array per frame (a copy into new memory).

Before timing, the three arrays are checked equal on every frame. Prints, per size, the median
time of the getter call alone and of ``process`` plus the getter (microseconds), and the
ratios. Usage: ``python benches/labels_view.py [--reps N] [--frames N] [--smoke]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import wheelleg

SIZES = [(200, 150), (320, 240), (640, 480), (1280, 720), (1920, 1080)]
KINDS = ("view", "out", "fresh")


def synthetic(w: int, h: int, n: int) -> list[np.ndarray]:
    """The criterion benches' frames: ``terrain_frame(w, h, 0.02 * i, i)`` (seed 1)."""
    scene = wheelleg.synth_scene(w, h, seed=1)
    return [np.ascontiguousarray(scene.render(0.02 * i, i)) for i in range(n)]


def check(frames: list[np.ndarray]) -> None:
    """The three ways give the same labels on every frame, equal to the standalone kernel."""
    h, w = frames[0].shape
    pipelines = {k: wheelleg.Pipeline(want_labels=True) for k in KINDS}
    buffer = np.empty((h, w), dtype=np.uint32)
    for i, f in enumerate(frames):
        for p in pipelines.values():
            p.process(f, 0.1 * i)
        view = pipelines["view"].labels_view()
        out = pipelines["out"].labels(out=buffer)
        fresh = pipelines["fresh"].labels()
        mask = pipelines["view"].landmark_mask()
        assert mask is not None
        _, labels = wheelleg.connected_components(mask, f, labels=True)
        for got in (view, out, fresh):
            assert got is not None
            np.testing.assert_array_equal(got, labels)


def measure(frames: list[np.ndarray], reps: int) -> dict[str, dict[str, float]]:
    """Median microseconds of the getter alone and of ``process`` plus the getter."""
    h, w = frames[0].shape
    pipelines = {k: wheelleg.Pipeline(want_labels=True) for k in KINDS}
    buffer = np.empty((h, w), dtype=np.uint32)
    getters = {
        "view": pipelines["view"].labels_view,
        "out": lambda: pipelines["out"].labels(out=buffer),
        "fresh": pipelines["fresh"].labels,
    }
    get: dict[str, list[int]] = {k: [] for k in KINDS}
    total: dict[str, list[int]] = {k: [] for k in KINDS}
    kept: dict[str, object] = {}  # each way's last array lives until its next frame is done
    clock = time.perf_counter_ns
    t = 0.0
    for rep in range(reps):
        for i, f in enumerate(frames):
            t += 0.1
            shift = (rep * len(frames) + i) % len(KINDS)
            for k in KINDS[shift:] + KINDS[:shift]:
                p = pipelines[k]
                t0 = clock()
                p.process(f, t)
                t1 = clock()
                kept[k] = getters[k]()
                t2 = clock()
                get[k].append(t2 - t1)
                total[k].append(t2 - t0)
    return {
        k: {
            "get": statistics.median(get[k]) / 1000,
            "total": statistics.median(total[k]) / 1000,
        }
        for k in KINDS
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=60, help="passes over the frames per size (60)")
    ap.add_argument("--frames", type=int, default=8, help="synthetic frames per size (8)")
    ap.add_argument("--smoke", action="store_true", help="small frames, agreement only")
    args = ap.parse_args()
    if args.smoke:
        for w, h in SIZES[:2]:
            check(synthetic(w, h, 3))
        print("labels_view, labels(out=) and labels() agree")
        return 0
    print(f"load average {os.getloadavg()[0]:.2f}; medians in us")
    print(
        "| frame | view() | labels(out=) | labels() | process + view() | process + out= | "
        "process + labels() | out= / view (getter) | out= / view (with process) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for w, h in SIZES:
        frames = synthetic(w, h, args.frames)
        check(frames)
        reps = args.reps if w < 1000 else max(1, args.reps // 4)
        m = measure(frames, reps)
        v, o, f = m["view"], m["out"], m["fresh"]
        print(
            f"| {w}x{h} | {v['get']:.2f} | {o['get']:.1f} | {f['get']:.1f} | {v['total']:.1f} | "
            f"{o['total']:.1f} | {f['total']:.1f} | {o['get'] / v['get']:.0f}x | "
            f"{o['total'] / v['total']:.2f}x |",
            flush=True,
        )
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
