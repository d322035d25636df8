"""Denoising from Python: ``denoise``, ``noise_sigma`` and ``Pipeline(denoise=...)``.

The filters are checked against numpy references (edges replicated, weighted means rounded
half up, the median of nine); the pipeline's rule against the same frames filtered by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from frames import HEIGHT, HORIZON, ROCKS, WIDTH, known_frame

import wheelleg
from wheelleg.cli import build_parser

KINDS = ("off", "box3", "gauss3", "median3", "gauss5")
WEIGHTS = {
    "box3": np.ones(3, dtype=np.int64),
    "gauss3": np.array([1, 2, 1], dtype=np.int64),
    "gauss5": np.array([1, 4, 6, 4, 1], dtype=np.int64),
}


def windows(frame: np.ndarray, r: int) -> np.ndarray:
    """Every pixel's ``(2r+1) x (2r+1)`` window, edges replicated: shape ``(H, W, k, k)``."""
    padded = np.pad(frame.astype(np.int64), r, mode="edge")
    return np.lib.stride_tricks.sliding_window_view(padded, (2 * r + 1, 2 * r + 1))


def reference(frame: np.ndarray, kind: str) -> np.ndarray:
    """The filter in numpy."""
    if kind == "off":
        return frame.copy()
    if kind == "median3":
        w = windows(frame, 1)
        return np.sort(w.reshape(*w.shape[:2], 9), axis=-1)[..., 4].astype(np.uint8)
    taps = WEIGHTS[kind]
    kernel = np.outer(taps, taps)
    total = int(kernel.sum())
    sums = np.einsum("hwij,ij->hw", windows(frame, len(taps) // 2), kernel)
    return ((sums + total // 2) // total).astype(np.uint8)


def reference_sigma(frame: np.ndarray, first: int) -> float | None:
    """Immerkaer's estimator over rows ``first..`` in numpy."""
    f = frame[first:].astype(np.int64)
    h, w = f.shape
    if h < 3 or w < 3:
        return None
    lap = (
        f[:-2, :-2]
        + f[:-2, 2:]
        + f[2:, :-2]
        + f[2:, 2:]
        - 2 * (f[:-2, 1:-1] + f[1:-1, :-2] + f[1:-1, 2:] + f[2:, 1:-1])
        + 4 * f[1:-1, 1:-1]
    )
    n = (w - 2) * (h - 2)
    return math.sqrt(math.pi / 2) * int(np.abs(lap).sum()) / (6.0 * n)


def noisy(w: int, h: int, seed: int, sigma: float = 7.0, level: int = 30) -> np.ndarray:
    """Dim ground with Gaussian pixel noise and a few dark rocks, no backdrop."""
    rng = np.random.default_rng(seed)
    frame = rng.normal(level, sigma, size=(h, w))
    for _ in range(4):
        y, x = int(rng.integers(0, h - 8)), int(rng.integers(0, w - 8))
        frame[y : y + 6, x : x + 6] = level // 4
    return np.clip(np.rint(frame), 0, 255).astype(np.uint8)


SIZES = [(1, 1), (1, 7), (7, 1), (2, 2), (3, 3), (4, 5), (33, 17), (64, 9), (97, 31)]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(("w", "h"), SIZES)
def test_each_filter_equals_its_numpy_reference(kind: str, w: int, h: int) -> None:
    rng = np.random.default_rng(w * 100 + h)
    frame = rng.integers(0, 256, size=(h, w), dtype=np.uint8)
    got = wheelleg.denoise(frame, kind)
    assert got.dtype == np.uint8
    assert got.shape == (h, w)
    np.testing.assert_array_equal(got, reference(frame, kind))
    assert not np.shares_memory(got, frame)


@pytest.mark.parametrize("kind", KINDS)
def test_crops_and_padded_rows_are_read_in_place(kind: str) -> None:
    rng = np.random.default_rng(5)
    big = rng.integers(0, 256, size=(70, 130), dtype=np.uint8)
    crop = big[7:59, 3:-11]  # a row stride larger than the row
    np.testing.assert_array_equal(wheelleg.denoise(crop, kind), reference(crop, kind))


def test_flat_stays_flat_and_the_median_removes_an_outlier() -> None:
    flat = np.full((9, 11), 30, dtype=np.uint8)
    flat[4, 5] = 120
    np.testing.assert_array_equal(wheelleg.denoise(flat, "median3"), np.full((9, 11), 30))
    box = wheelleg.denoise(flat, "box3")
    assert box[4, 5] == 40  # (8 * 30 + 120) / 9
    assert box[0, 0] == 30


@pytest.mark.parametrize("kind", KINDS)
def test_out_receives_the_result(kind: str) -> None:
    frame = noisy(90, 40, 1)
    out = np.full_like(frame, 7)
    assert wheelleg.denoise(frame, kind, out=out) is out
    np.testing.assert_array_equal(out, reference(frame, kind))
    small = noisy(20, 10, 2)
    other = np.empty_like(small)
    assert wheelleg.denoise(small, kind, out=other) is other  # the scratch follows the size
    np.testing.assert_array_equal(other, reference(small, kind))
    in_place = frame.copy()
    assert wheelleg.denoise(in_place, kind, out=in_place) is in_place
    np.testing.assert_array_equal(in_place, reference(frame, kind))


def test_bad_arguments_are_typed_errors() -> None:
    frame = noisy(20, 10, 3)
    with pytest.raises(wheelleg.ConfigError, match=r"kind must be one of .*\"box3\".*got \"box\""):
        wheelleg.denoise(frame, "box")
    with pytest.raises(wheelleg.ConfigError, match="kind"):
        wheelleg.denoise(frame, "BOX3")
    with pytest.raises(wheelleg.FrameError, match="dtype"):
        wheelleg.denoise(frame.astype(np.float32), "box3")
    with pytest.raises(wheelleg.FrameError, match="2-D"):
        wheelleg.denoise(np.zeros((4, 4, 3), dtype=np.uint8), "box3")
    with pytest.raises(wheelleg.FrameError, match="empty"):
        wheelleg.denoise(np.zeros((0, 4), dtype=np.uint8), "box3")
    for bad, words in [
        (np.empty((10, 21), dtype=np.uint8), r"shape \(10, 20\)"),
        (np.empty((10, 20), dtype=np.uint16), "dtype"),
        (np.empty((20, 10), dtype=np.uint8).T, "strides"),
        ([[0] * 20] * 10, "got list"),
    ]:
        with pytest.raises(wheelleg.FrameError, match=words):
            wheelleg.denoise(frame, "box3", out=bad)
    read_only = np.zeros_like(frame)
    read_only.setflags(write=False)
    with pytest.raises(wheelleg.FrameError, match="cannot be written"):
        wheelleg.denoise(frame, "box3", out=read_only)
    assert not read_only.any()


@pytest.mark.parametrize(("w", "h"), [(3, 3), (5, 4), (64, 40), (200, 150)])
def test_noise_sigma_equals_its_numpy_reference(w: int, h: int) -> None:
    frame = noisy(w, h, 4) if min(w, h) > 8 else np.arange(w * h, dtype=np.uint8).reshape(h, w)
    for first in {0, 1, h // 2, h - 3, h - 2, h}:
        assert wheelleg.noise_sigma(frame, first) == reference_sigma(frame, first), first
    assert wheelleg.noise_sigma(frame) == reference_sigma(frame, 0)


def test_noise_sigma_measures_the_noise() -> None:
    assert wheelleg.noise_sigma(np.full((30, 40), 80, dtype=np.uint8)) == 0.0
    assert wheelleg.noise_sigma(np.zeros((2, 40), dtype=np.uint8)) is None
    assert wheelleg.noise_sigma(np.zeros((40, 2), dtype=np.uint8)) is None
    sigma = wheelleg.noise_sigma(noisy(300, 200, 5, sigma=7.0, level=120))
    assert sigma is not None
    assert 6.0 < sigma < 8.0
    for bad in (-1, 31):
        with pytest.raises(wheelleg.ConfigError, match="first_row"):
            wheelleg.noise_sigma(np.zeros((30, 40), dtype=np.uint8), bad)
    with pytest.raises(wheelleg.FrameError):
        wheelleg.noise_sigma(np.zeros((30, 40), dtype=np.int8))


# --- the pipeline -------------------------------------------------------------------------------


def results(pipeline: wheelleg.Pipeline, frame: np.ndarray, t: float = 0.0) -> tuple:
    """Everything a frame gives: the report and the three images."""
    report = pipeline.process(frame, t).to_dict()
    return (
        report,
        pipeline.labels(),
        pipeline.landmark_mask(),
        pipeline.landmark_display(),
    )


def assert_same(a: tuple, b: tuple) -> None:
    assert a[0] == b[0]
    for x, y in zip(a[1:], b[1:], strict=True):
        np.testing.assert_array_equal(x, y)


def images_pipeline(**options: object) -> wheelleg.Pipeline:
    return wheelleg.Pipeline(want_labels=True, want_display=True, **options)  # type: ignore[arg-type]


@pytest.mark.parametrize("kind", KINDS[1:])
def test_a_pipeline_that_always_filters_sees_the_filtered_frame(kind: str) -> None:
    always = images_pipeline(denoise=kind, denoise_min_std=0.0, denoise_min_noise=0.0)
    plain = images_pipeline()
    assert always.denoise == kind
    assert plain.denoise == "off"
    for i, frame in enumerate([noisy(120, 90, 6), known_frame(), noisy(64, 48, 7, sigma=3)]):
        got = results(always, frame, 0.1 * i)
        want = results(plain, wheelleg.denoise(frame, kind), 0.1 * i)
        assert_same(got, want)


def test_denoising_changes_the_landmarks_of_a_noisy_frame() -> None:
    frame = noisy(160, 120, 8, sigma=8.0)
    off = wheelleg.Pipeline().process(frame, 0.0)
    on = wheelleg.Pipeline(denoise="box3").process(frame, 0.0)
    assert len(on.regions) < len(off.regions)  # noise fragments the landmarks without it


def test_the_rule_filters_only_noisy_frames() -> None:
    """The default rule (box3 when ``s_g >= 0.14 A_g`` and the ground window's noise
    ``>= 0.08 A_g``) against the decision computed here from the raw frame."""
    rule = images_pipeline(denoise="box3")
    plain = images_pipeline()
    seen = set()
    frames = [
        noisy(120, 90, 9, sigma=7.0, level=30),  # the twin's 5 % light: filtered
        noisy(120, 90, 10, sigma=2.0, level=150),  # well lit: not
        known_frame(),  # no noise at all: not
        noisy(120, 90, 11, sigma=5.0, level=30),  # noisy, but not enough
    ]
    for i, frame in enumerate(frames):
        sig = wheelleg.ground_signature(frame)
        first = frame.shape[0] - sig.count // frame.shape[1]
        sigma = wheelleg.noise_sigma(frame, first)
        noisy_frame = sig.std >= 0.14 * sig.mean and sigma is not None and sigma >= 0.08 * sig.mean
        seen.add(noisy_frame)
        want = results(plain, wheelleg.denoise(frame, "box3") if noisy_frame else frame, 0.1 * i)
        assert_same(results(rule, frame, 0.1 * i), want)
    assert seen == {True, False}  # both branches were taken


def test_the_thresholds_are_used() -> None:
    frame = noisy(120, 90, 12, sigma=5.0, level=30)
    sig = wheelleg.ground_signature(frame)
    assert sig.std / sig.mean < 0.5
    strict = wheelleg.Pipeline(denoise="median3", denoise_min_std=0.5)
    lenient = wheelleg.Pipeline(denoise="median3", denoise_min_std=0.0, denoise_min_noise=0.0)
    plain = wheelleg.Pipeline()
    assert strict.process(frame, 0.0).to_dict() == plain.process(frame, 0.0).to_dict()
    filtered = plain.process(wheelleg.denoise(frame, "median3"), 1.0).to_dict()
    got = lenient.process(frame, 1.0).to_dict()
    assert got == filtered
    assert got != strict.process(frame, 1.0).to_dict()


def test_off_and_none_are_the_thesis(frame: np.ndarray) -> None:
    for options in ({}, {"denoise": None}, {"denoise": "off"}):
        p = images_pipeline(**options)
        assert p.denoise == "off"
        assert_same(results(p, frame), results(images_pipeline(), frame))
    report = wheelleg.Pipeline(denoise="gauss5").process(frame, 0.0)
    assert report.horizon is not None
    assert report.horizon.row == HORIZON  # a clean frame is never filtered
    assert len(report.regions) == len(ROCKS)


@pytest.mark.parametrize(
    ("options", "words"),
    [
        ({"denoise": "box"}, r"denoise must be one of .*got \"box\""),
        ({"denoise": ""}, "denoise must be one of"),
        ({"denoise": "Box3"}, "denoise"),
        ({"denoise": "box3", "denoise_min_std": -0.1}, "denoise_min_std must be finite and >= 0"),
        ({"denoise_min_std": math.nan}, "denoise_min_std"),
        ({"denoise_min_noise": math.inf}, "denoise_min_noise must be finite and >= 0"),
        ({"denoise": "gauss3", "denoise_min_noise": -1.0}, "denoise_min_noise"),
    ],
)
def test_bad_denoise_options_are_value_errors_naming_the_field(
    options: dict[str, object], words: str
) -> None:
    with pytest.raises(wheelleg.ConfigError, match=words) as err:
        wheelleg.Pipeline(**options)  # type: ignore[arg-type]
    assert isinstance(err.value, ValueError)
    with pytest.raises(TypeError):
        wheelleg.Pipeline(denoise=3)  # type: ignore[arg-type]


# --- the command line ---------------------------------------------------------------------------


def test_the_command_line_flag() -> None:
    from wheelleg.cli import _pipeline

    parser = build_parser()
    for argv, want in [
        ([], "off"),
        (["--denoise"], "box3"),
        (["--denoise", "median3"], "median3"),
        (["--denoise", "off"], "off"),
    ]:
        for command in (["watch", "0"], ["analyze", "x.png", "--out", "o"]):
            args = parser.parse_args([*command, *argv])
            assert args.denoise == want
            assert _pipeline(args, detector=command[0] == "watch").denoise == want
        drive = parser.parse_args(["drive", "--config", "r.toml", *argv])
        assert drive.denoise == want
    with pytest.raises(SystemExit):
        parser.parse_args(["watch", "0", "--denoise", "blur"])


def test_analyze_with_denoise_reports_the_filtered_frame(tmp_path) -> None:
    cv2 = pytest.importorskip("cv2")
    pytest.importorskip("matplotlib")
    import io
    import json

    from wheelleg.cli import main

    frame = noisy(WIDTH, HEIGHT, 13, sigma=7.0)
    path = tmp_path / "dim.png"
    cv2.imwrite(str(path), frame)
    counts = {}
    for flag in ([], ["--denoise"]):
        out, err = io.StringIO(), io.StringIO()
        code = main(
            ["analyze", str(path), "--out", str(tmp_path / "o"), *flag], stdout=out, stderr=err
        )
        assert code == 0, err.getvalue()
        counts[bool(flag)] = json.loads(out.getvalue().splitlines()[0])["landmark_pixels"]
    for on, kind in ((False, None), (True, "box3")):
        want = wheelleg.Pipeline(denoise=kind).process(frame, 0.0).landmark_pixels
        assert counts[on] == want
    assert counts[True] != counts[False]


def test_drive_gives_denoise_to_its_pipeline(tmp_path, monkeypatch) -> None:
    pytest.importorskip("cv2")
    from test_drive import write_config

    from wheelleg import driver
    from wheelleg.cli import main

    class Built(Exception):
        pass

    seen: list[object] = []

    def pipeline(**options: object) -> wheelleg.Pipeline:
        seen.append(options.get("denoise"))
        wheelleg.Pipeline(**options)  # type: ignore[arg-type]  # the options are valid
        raise Built

    monkeypatch.setattr(driver, "Pipeline", pipeline)
    config = str(write_config(tmp_path))
    for flag in ([], ["--denoise"], ["--denoise", "gauss5"]):
        with pytest.raises(Built):
            main(["drive", "--config", config, "--dry-run", *flag])
    assert seen == ["off", "box3", "gauss5"]
