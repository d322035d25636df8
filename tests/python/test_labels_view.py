"""``Pipeline.labels_view()``: the label image as a read-only array over the frame's own buffer.

The rule: a view shows the labels of the frame it was taken after, for as long as it lives.
The next ``process`` never changes it (the pipeline paints the next frame into another buffer
while a view is alive) and it outlives the pipeline; a buffer is reused only once every view
of it (slices included) is gone.
"""

from __future__ import annotations

import gc

import numpy as np
import pytest
from frames import HEIGHT, ROCKS, WIDTH, Rock, known_frame

import wheelleg

OTHER_ROCKS = (Rock(30, 25, 6, 4, 20), Rock(60, 40, 3, 3, 10), Rock(5, 50, 2, 2, 15))
SCENES = (ROCKS, OTHER_ROCKS, (), ROCKS[:1], OTHER_ROCKS)


def expected_labels(rocks: tuple[Rock, ...]) -> np.ndarray:
    """The label image of ``known_frame(rocks=rocks)``: rocks numbered in raster order of their
    first pixel."""
    labels = np.zeros((HEIGHT, WIDTH), dtype=np.uint32)
    for i, rock in enumerate(sorted(rocks, key=lambda r: (r.y, r.x))):
        labels[rock.y : rock.y + rock.h, rock.x : rock.x + rock.w] = i + 1
    return labels


@pytest.fixture
def pipeline() -> wheelleg.Pipeline:
    return wheelleg.Pipeline(want_labels=True)


def test_the_view_is_the_label_image_read_only(pipeline: wheelleg.Pipeline) -> None:
    pipeline.process(known_frame(), 0.0)
    view = pipeline.labels_view()
    assert view is not None
    assert view.dtype == np.uint32
    assert view.shape == (HEIGHT, WIDTH)
    assert view.flags.c_contiguous
    np.testing.assert_array_equal(view, expected_labels(ROCKS))
    np.testing.assert_array_equal(view, pipeline.labels())
    assert not view.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        view[30, 10] = 0
    with pytest.raises(ValueError, match="WRITEABLE"):
        view.setflags(write=True)  # its memory is not the caller's to write
    assert not view[20:].flags.writeable
    np.testing.assert_array_equal(view, expected_labels(ROCKS))


def test_calls_for_one_frame_share_one_buffer(pipeline: wheelleg.Pipeline) -> None:
    pipeline.process(known_frame(), 0.0)
    a, b = pipeline.labels_view(), pipeline.labels_view()
    assert a is not None
    assert b is not None
    assert a is not b
    assert np.shares_memory(a, b)
    assert a.base is b.base


def test_the_next_frame_never_changes_an_earlier_view(pipeline: wheelleg.Pipeline) -> None:
    kept = []
    for i, rocks in enumerate(SCENES):
        pipeline.process(known_frame(rocks=rocks), 0.1 * i)
        view = pipeline.labels_view()
        assert view is not None
        kept.append((rocks, view, view[25:45, 5:65]))
    for rocks, view, part in kept:
        np.testing.assert_array_equal(view, expected_labels(rocks))
        np.testing.assert_array_equal(part, expected_labels(rocks)[25:45, 5:65])
    views = [view for _, view, _ in kept]
    for i, a in enumerate(views):
        for b in views[i + 1 :]:
            assert not np.shares_memory(a, b)


def test_a_slice_alone_keeps_its_frame(pipeline: wheelleg.Pipeline) -> None:
    pipeline.process(known_frame(), 0.0)
    view = pipeline.labels_view()
    assert view is not None
    part = view[28:42, 8:60]
    del view
    gc.collect()
    for i, rocks in enumerate(SCENES[1:]):
        pipeline.process(known_frame(rocks=rocks), 0.1 * (i + 1))
        now = pipeline.labels_view()
        assert now is not None
        assert not np.shares_memory(now, part)
        np.testing.assert_array_equal(now, expected_labels(rocks))
        del now
    np.testing.assert_array_equal(part, expected_labels(ROCKS)[28:42, 8:60])


def test_a_view_outlives_its_pipeline() -> None:
    pipeline = wheelleg.Pipeline(want_labels=True)
    pipeline.process(known_frame(), 0.0)
    view = pipeline.labels_view()
    del pipeline
    gc.collect()
    other = wheelleg.Pipeline(want_labels=True)  # reuses freed memory if any was freed
    for i, rocks in enumerate(SCENES):
        other.process(known_frame(rocks=rocks), 0.1 * i)
        other.labels()
    np.testing.assert_array_equal(view, expected_labels(ROCKS))


def test_buffers_are_reused_once_their_views_are_gone(pipeline: wheelleg.Pipeline) -> None:
    """A loop that keeps the last frame's view while processing the next one uses two
    buffers in turn, each repainted in full (no labels of an older frame left behind)."""
    addresses = set()
    view = None
    for i in range(12):
        rocks = SCENES[i % len(SCENES)]
        pipeline.process(known_frame(rocks=rocks), 0.1 * i)
        view = pipeline.labels_view()
        assert view is not None
        addresses.add(view.ctypes.data)
        np.testing.assert_array_equal(view, expected_labels(rocks))
    assert len(addresses) == 2


def test_no_view_without_labels(frame: np.ndarray) -> None:
    labelled = wheelleg.Pipeline(want_labels=True)
    assert labelled.labels_view() is None  # before any frame
    plain = wheelleg.Pipeline()
    plain.process(frame, 0.0)
    assert plain.labels_view() is None  # not asked for
    labelled.process(frame, 0.0)
    view = labelled.labels_view()
    assert view is not None
    with pytest.raises(wheelleg.ConfigError):
        labelled.process(known_frame(rocks=()), -1.0)  # time went backwards: frame dropped
    assert labelled.labels_view() is None
    assert labelled.labels() is None
    np.testing.assert_array_equal(view, expected_labels(ROCKS))
    with pytest.raises(wheelleg.FrameError):
        labelled.process(frame.astype(np.float32), 1.0)
    assert labelled.labels_view() is None
    labelled.process(known_frame(rocks=OTHER_ROCKS), 1.0)
    np.testing.assert_array_equal(labelled.labels_view(), expected_labels(OTHER_ROCKS))


def test_views_follow_a_change_of_frame_size(pipeline: wheelleg.Pipeline) -> None:
    pipeline.process(known_frame(), 0.0)
    small = pipeline.labels_view()
    pipeline.process(known_frame(width=2 * WIDTH, height=HEIGHT + 10), 0.1)
    big = pipeline.labels_view()
    assert big is not None
    assert big.shape == (HEIGHT + 10, 2 * WIDTH)
    assert np.count_nonzero(big) == sum(r.area for r in ROCKS)
    del big
    gc.collect()
    pipeline.process(known_frame(rocks=OTHER_ROCKS), 0.2)  # back to small: a buffer shrinks
    np.testing.assert_array_equal(pipeline.labels_view(), expected_labels(OTHER_ROCKS))
    np.testing.assert_array_equal(small, expected_labels(ROCKS))


def test_labels_and_out_agree_with_the_view(pipeline: wheelleg.Pipeline) -> None:
    out = np.empty((HEIGHT, WIDTH), dtype=np.uint32)
    for i, rocks in enumerate(SCENES):
        pipeline.process(known_frame(rocks=rocks), 0.1 * i)
        view = pipeline.labels_view()
        assert pipeline.labels(out=out) is out
        fresh = pipeline.labels()
        assert fresh is not None
        assert fresh.flags.writeable
        assert not np.shares_memory(fresh, view)
        np.testing.assert_array_equal(out, view)
        np.testing.assert_array_equal(fresh, view)


def test_the_view_matches_connected_components_on_synthetic_scenes() -> None:
    """The pipeline's regions and labels against the standalone kernel on its landmark mask,
    at sizes with rows that are not a multiple of any vector width."""
    for w, h in [(200, 150), (97, 61), (321, 47)]:
        scene = wheelleg.synth_scene(w, h, seed=3)
        pipeline = wheelleg.Pipeline(want_labels=True)
        for i in range(3):
            frame = scene.render(0.05 * i, i)
            report = pipeline.process(frame, 0.1 * i)
            view = pipeline.labels_view()
            mask = pipeline.landmark_mask()
            assert view is not None
            assert mask is not None
            regions, labels = wheelleg.connected_components(mask, frame, labels=True)
            np.testing.assert_array_equal(view, labels)
            assert len(regions) == len(report.regions) == int(view.max(initial=0))
            np.testing.assert_array_equal(regions.area, report.regions.area)
