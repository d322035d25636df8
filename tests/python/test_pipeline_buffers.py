"""What ``Pipeline.process`` builds per call, and the caller's buffers for its images.

The rule: every array the pipeline returns belongs to the caller and the next frame never
changes it. ``out=`` hands a caller's array over for one call: it is overwritten with that
frame's image and returned, so one buffer reused from frame to frame allocates nothing.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from frames import GROUND, HEIGHT, HORIZON, ROCKS, WIDTH, Rock, known_frame

import wheelleg

OTHER_ROCKS = (Rock(30, 25, 6, 4, 20),)


def dotted_frame(width: int = 200, height: int = 150, step: int = 3) -> tuple[np.ndarray, int]:
    """The known scene's sky and ground with isolated dark dots below the horizon, one region
    each, kept out of the ground window (the bottom sixth); also the number of dots."""
    frame = np.full((height, width), GROUND, dtype=np.uint8)
    frame[: HORIZON + 1] = 80
    rows = range(HORIZON + 3, height - height // 6 - 2, step)
    cols = range(1, width - 1, step)
    for y in rows:
        frame[y, 1 : width - 1 : step] = 20
    return frame, len(rows) * len(cols)


@pytest.fixture
def pipeline() -> wheelleg.Pipeline:
    return wheelleg.Pipeline(want_labels=True, want_display=True)


def test_out_receives_the_images_and_is_returned(
    pipeline: wheelleg.Pipeline, frame: np.ndarray
) -> None:
    pipeline.process(frame, 0.0)
    labels = np.full((HEIGHT, WIDTH), 7, dtype=np.uint32)
    mask = np.full((HEIGHT, WIDTH), 7, dtype=np.uint8)
    display = np.full((HEIGHT, WIDTH), 7, dtype=np.uint8)
    assert pipeline.labels(out=labels) is labels
    assert pipeline.landmark_mask(out=mask) is mask
    assert pipeline.landmark_display(out=display) is display
    np.testing.assert_array_equal(labels, pipeline.labels())
    np.testing.assert_array_equal(mask, pipeline.landmark_mask())
    np.testing.assert_array_equal(display, pipeline.landmark_display())
    assert np.count_nonzero(labels) == sum(r.area for r in ROCKS)
    assert set(np.unique(labels)) == {0, 1, 2}


def test_one_out_buffer_follows_the_frames(pipeline: wheelleg.Pipeline) -> None:
    labels = np.empty((HEIGHT, WIDTH), dtype=np.uint32)
    mask = np.empty((HEIGHT, WIDTH), dtype=np.uint8)
    for i, rocks in enumerate((ROCKS, OTHER_ROCKS, (), ROCKS)):
        pipeline.process(known_frame(rocks=rocks), 0.1 * i)
        pipeline.labels(out=labels)
        pipeline.landmark_mask(out=mask)
        assert np.count_nonzero(labels) == sum(r.area for r in rocks)
        assert np.count_nonzero(mask) == sum(r.area for r in rocks)
        assert int(labels.max()) == len(rocks)


def test_arrays_returned_are_never_changed_by_the_next_frame(pipeline: wheelleg.Pipeline) -> None:
    pipeline.process(known_frame(), 0.0)
    fresh = pipeline.labels()
    assert fresh is not None
    mine = np.empty((HEIGHT, WIDTH), dtype=np.uint32)
    pipeline.labels(out=mine)
    mask = pipeline.landmark_mask()
    view = fresh[25:45, 5:65]  # a view keeps nothing alive that the pipeline would reuse
    before = (fresh.copy(), mine.copy(), None if mask is None else mask.copy(), view.copy())
    for i, rocks in enumerate((OTHER_ROCKS, ())):
        pipeline.process(known_frame(rocks=rocks), 0.1 * (i + 1))
        pipeline.labels()
        pipeline.landmark_mask()
    np.testing.assert_array_equal(fresh, before[0])
    np.testing.assert_array_equal(mine, before[1])
    np.testing.assert_array_equal(mask, before[2])
    np.testing.assert_array_equal(view, before[3])
    assert np.count_nonzero(fresh) == sum(r.area for r in ROCKS)


def test_two_calls_give_two_arrays(pipeline: wheelleg.Pipeline, frame: np.ndarray) -> None:
    pipeline.process(frame, 0.0)
    a, b = pipeline.labels(), pipeline.labels()
    assert a is not None
    assert b is not None
    assert a is not b
    assert not np.shares_memory(a, b)
    a[:] = 0  # the caller's to write
    assert np.count_nonzero(b) == sum(r.area for r in ROCKS)
    assert np.count_nonzero(pipeline.labels()) == sum(r.area for r in ROCKS)


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda: np.empty((HEIGHT, WIDTH), dtype=np.int32), "dtype int32"),
        (lambda: np.empty((HEIGHT, WIDTH), dtype=np.uint8), "dtype uint8"),
        (lambda: np.empty((HEIGHT, WIDTH + 1), dtype=np.uint32), "shape (60, 81)"),
        (lambda: np.empty((WIDTH, HEIGHT), dtype=np.uint32).T, "strides"),
        (lambda: np.empty((HEIGHT, 2 * WIDTH), dtype=np.uint32)[:, ::2], "strides"),
        (lambda: np.empty(HEIGHT * WIDTH, dtype=np.uint32), "shape (4800,)"),
        (lambda: [[0] * WIDTH] * HEIGHT, "got list"),
    ],
)
def test_a_wrong_out_is_refused(
    pipeline: wheelleg.Pipeline, frame: np.ndarray, make, words: str
) -> None:
    pipeline.process(frame, 0.0)
    with pytest.raises(wheelleg.FrameError, match="uint32") as err:
        pipeline.labels(out=make())
    assert words in str(err.value)


def test_a_read_only_out_is_refused_and_left_alone(
    pipeline: wheelleg.Pipeline, frame: np.ndarray
) -> None:
    pipeline.process(frame, 0.0)
    out = np.zeros((HEIGHT, WIDTH), dtype=np.uint32)
    out.setflags(write=False)
    with pytest.raises(wheelleg.FrameError, match="cannot be written"):
        pipeline.labels(out=out)
    assert not out.any()
    mask = np.zeros((HEIGHT, WIDTH), dtype=np.uint8)
    mask.setflags(write=False)
    with pytest.raises(wheelleg.FrameError, match="uint8"):
        pipeline.landmark_mask(out=mask)
    with pytest.raises(wheelleg.FrameError, match="shape"):
        pipeline.landmark_display(out=np.zeros((HEIGHT, WIDTH + 1), dtype=np.uint8))
    # the pipeline goes on as before
    assert pipeline.labels(out=np.zeros((HEIGHT, WIDTH), dtype=np.uint32)) is not None


def test_out_follows_a_change_of_frame_size(pipeline: wheelleg.Pipeline) -> None:
    pipeline.process(known_frame(), 0.0)
    small = np.empty((HEIGHT, WIDTH), dtype=np.uint32)
    pipeline.labels(out=small)
    pipeline.process(known_frame(width=2 * WIDTH, height=HEIGHT + 10), 0.1)
    with pytest.raises(wheelleg.FrameError, match=r"shape \(70, 160\)"):
        pipeline.labels(out=small)
    big = np.empty((HEIGHT + 10, 2 * WIDTH), dtype=np.uint32)
    assert pipeline.labels(out=big) is big
    assert np.count_nonzero(big) == sum(r.area for r in ROCKS)


def test_no_image_leaves_out_alone(frame: np.ndarray) -> None:
    plain = wheelleg.Pipeline()
    out = np.full((HEIGHT, WIDTH), 9, dtype=np.uint32)
    assert plain.labels(out=out) is None  # before any frame
    plain.process(frame, 0.0)
    assert plain.labels(out=out) is None  # not asked for
    shown = np.full((HEIGHT, WIDTH), 9, dtype=np.uint8)
    assert plain.landmark_display(out=shown) is None
    assert (out == 9).all()
    assert (shown == 9).all()
    with pytest.raises(wheelleg.FrameError, match="uint32"):
        plain.labels(out=out.astype(np.int64))  # a wrong out is wrong with or without labels
    with pytest.raises(wheelleg.FrameError, match="got list"):
        plain.landmark_display(out=[[0] * WIDTH] * HEIGHT)
    with pytest.raises(wheelleg.ConfigError):
        plain.process(frame, -1.0)  # time went backwards: the frame is dropped
    mask = np.full((HEIGHT, WIDTH), 9, dtype=np.uint8)
    assert plain.landmark_mask(out=mask) is None  # after a frame that failed
    assert (mask == 9).all()


def test_the_report_builds_its_parts_once(frame: np.ndarray) -> None:
    report = wheelleg.Pipeline().process(frame, 0.0)
    assert report.signature is report.signature
    assert report.horizon is report.horizon
    assert report.verdict is report.verdict
    assert report.regions is report.regions
    assert report.regions.area is report.regions.area
    assert not report.regions.area.flags.writeable
    assert report.horizon is not None
    assert report.horizon.row == HORIZON
    assert report.to_dict()["verdict"] == report.verdict.to_dict()
    assert wheelleg.Pipeline().process(known_frame(horizon=None), 0.0).horizon is None


def test_many_regions_do_not_make_many_python_objects() -> None:
    dotted, dots = dotted_frame()
    pipeline = wheelleg.Pipeline()
    report = pipeline.process(dotted, 0.0)
    assert len(report.regions) == dots > 1000
    kept = [pipeline.process(dotted, 0.1 * (i + 1)) for i in range(3)]  # warm up
    before = sys.getallocatedblocks()
    kept += [pipeline.process(dotted, 1.0 + 0.1 * i) for i in range(50)]
    per_report = (sys.getallocatedblocks() - before) / 50
    assert per_report < 8, f"{per_report} Python allocations per report of {dots} regions"
    assert len(kept[-1].regions.cx) == dots  # the columns are there when asked for


def test_process_ns_is_process_plus_a_time() -> None:
    dotted, _ = dotted_frame(120, 90)
    a, b = wheelleg.Pipeline(), wheelleg.Pipeline()
    for i in range(3):
        expected = a.process(dotted, 0.1 * i).to_dict()
        report, ns = b._process_ns(dotted, 0.1 * i)
        assert report.to_dict() == expected
        assert isinstance(ns, int)
        assert 0 < ns < 10**9
    with pytest.raises(wheelleg.FrameError):
        b._process_ns(dotted.astype(np.float32), 1.0)
    with pytest.raises(wheelleg.ConfigError):
        b._process_ns(dotted, 0.0)  # time went backwards
