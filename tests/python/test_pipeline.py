"""The Pipeline and the immobility detector on known and synthetic sequences."""

from __future__ import annotations

import json

import numpy as np
import pytest
from frames import GROUND, HEIGHT, HORIZON, ROCKS, WIDTH, known_frame

import wheelleg

FPS = 10.0


def test_report_of_the_known_frame(frame: np.ndarray) -> None:
    report = wheelleg.Pipeline().process(frame, 0.25)
    assert report.timestamp == 0.25
    assert report.signature.mean == pytest.approx(GROUND)
    assert report.horizon is not None
    assert report.horizon.row == HORIZON
    assert report.landmark_pixels == sum(r.area for r in ROCKS)
    assert len(report.regions) == len(ROCKS)
    assert sorted(report.regions.area.tolist()) == sorted(r.area for r in ROCKS)
    assert report.verdict.kind == "unknown"  # no reference yet


def test_report_to_dict_is_json_ready(frame: np.ndarray) -> None:
    report = wheelleg.Pipeline().process(frame, 0.25)
    record = report.to_dict()
    text = json.dumps(record, allow_nan=False)
    again = json.loads(text)
    assert again["timestamp"] == 0.25
    assert json.dumps(again, sort_keys=True) == json.dumps(record, sort_keys=True)


def test_report_is_frozen(frame: np.ndarray) -> None:
    report = wheelleg.Pipeline().process(frame, 0.0)
    with pytest.raises(AttributeError):
        report.timestamp = 3.0  # type: ignore[misc]
    with pytest.raises(AttributeError):
        report.verdict.kind = "stuck"  # type: ignore[misc]


def test_images_of_the_last_frame(frame: np.ndarray) -> None:
    plain = wheelleg.Pipeline()
    plain.process(frame, 0.0)
    assert plain.landmark_display() is None  # kept only when asked for
    assert plain.labels() is None
    pipeline = wheelleg.Pipeline(want_labels=True, want_display=True)
    pipeline.process(frame, 0.0)
    sig = wheelleg.ground_signature(frame)
    np.testing.assert_array_equal(
        pipeline.landmark_mask(), wheelleg.landmark_mask(frame, sig, HORIZON)
    )
    np.testing.assert_array_equal(
        pipeline.landmark_display(), wheelleg.landmark_display(frame, sig, HORIZON)
    )
    labels = pipeline.labels()
    assert labels is not None
    assert labels.shape == (HEIGHT, WIDTH)
    assert len(np.unique(labels)) == len(ROCKS) + 1  # background + one label per rock


def test_results_of_a_frame_survive_the_next_frame(frame: np.ndarray) -> None:
    pipeline = wheelleg.Pipeline()
    first = pipeline.process(frame, 0.0)
    mask = pipeline.landmark_mask()
    pipeline.process(known_frame(rocks=()), 0.1)
    assert first.landmark_pixels == sum(r.area for r in ROCKS)
    assert len(first.regions) == len(ROCKS)
    assert np.count_nonzero(mask) == sum(r.area for r in ROCKS)


def run(frames: list[np.ndarray], pipeline: wheelleg.Pipeline | None = None) -> list[str]:
    pipeline = pipeline or wheelleg.Pipeline()
    return [pipeline.process(f, i / FPS).verdict.kind for i, f in enumerate(frames)]


@pytest.fixture(scope="module")
def scene() -> wheelleg.SyntheticScene:
    return wheelleg.synth_scene(200, 150, seed=3)


def test_a_frozen_scene_is_stuck_after_tau_and_not_before(scene: wheelleg.SyntheticScene) -> None:
    frames = [scene.render(0.0, i) for i in range(80)]  # 8 s at 10 fps, sensor noise only
    kinds = run(frames, wheelleg.Pipeline(tau=5.0))
    assert all(k == "unknown" for k in kinds[:50]), kinds[:50]  # no reference before 5 s
    assert all(k == "stuck" for k in kinds[50:]), kinds[50:]


def test_a_moving_scene_is_moving(scene: wheelleg.SyntheticScene) -> None:
    frames = [scene.render(0.04 * i, i) for i in range(80)]  # 0.4 m/s
    kinds = run(frames, wheelleg.Pipeline(tau=5.0))
    assert all(k == "moving" for k in kinds[50:]), kinds[50:]


def test_verdict_evidence_and_timestamp(scene: wheelleg.SyntheticScene) -> None:
    pipeline = wheelleg.Pipeline(tau=1.0)
    report = None
    for i in range(15):  # 8 fps: timestamps are exact binary fractions
        report = pipeline.process(scene.render(0.0, i), i / 8.0)
    assert report is not None
    verdict = report.verdict
    assert verdict.kind == "stuck"
    assert verdict.timestamp == 14 / 8.0
    assert verdict.reason is None
    evidence = verdict.evidence
    assert evidence["reference_age"] == 1.0  # the newest frame at least tau older: t = 0.75
    assert set(evidence["criteria_held"]) == {"ground", "horizon", "landmarks"}
    assert evidence["first_failed"] is None
    assert evidence["landmarks_matched"] >= 1
    assert evidence["landmarks_matched"] == evidence["landmarks_current"]
    assert verdict.to_dict()["kind"] == "stuck"


def test_unknown_verdicts_say_why(scene: wheelleg.SyntheticScene) -> None:
    pipeline = wheelleg.Pipeline(tau=1.0)
    verdict = pipeline.process(scene.render(0.0, 0), 0.0).verdict
    assert verdict.kind == "unknown"
    assert verdict.reason == "no_reference"
    assert verdict.evidence["reason"] == "no_reference"


def test_moving_verdicts_name_the_failed_criterion(scene: wheelleg.SyntheticScene) -> None:
    pipeline = wheelleg.Pipeline(tau=1.0)
    verdict = None
    for i in range(15):
        verdict = pipeline.process(scene.render(0.05 * i, i), i / 8.0).verdict
    assert verdict is not None
    assert verdict.kind == "moving"
    assert verdict.evidence["first_failed"] in {"ground", "horizon", "landmarks"}
    assert verdict.evidence["first_failed"] not in verdict.evidence["criteria_held"]


def test_reset_detector_forgets_the_reference(scene: wheelleg.SyntheticScene) -> None:
    pipeline = wheelleg.Pipeline(tau=1.0)
    for i in range(15):
        pipeline.process(scene.render(0.0, i), i / FPS)
    pipeline.reset_detector()
    assert pipeline.process(scene.render(0.0, 15), 1.5).verdict.kind == "unknown"


def test_featureless_ground_is_unknown() -> None:
    rng = np.random.default_rng(0)
    kinds = run(
        [
            np.clip(140 + rng.normal(0, 2, size=(150, 200)), 0, 255).astype(np.uint8)
            for _ in range(70)
        ],
        wheelleg.Pipeline(tau=5.0),
    )
    assert set(kinds) == {"unknown"}


def test_the_detector_alone(scene: wheelleg.SyntheticScene) -> None:
    detector = wheelleg.ImmobilityDetector(tau=1.0, alpha=2.0)
    pipeline = wheelleg.Pipeline(tau=1.0)
    kinds = []
    for i in range(15):
        frame = scene.render(0.0, i)
        report = pipeline.process(frame, i / FPS)
        horizon = None if report.horizon is None else report.horizon.row
        verdict = detector.update(i / FPS, report.signature, horizon, report.regions)
        assert verdict.kind == report.verdict.kind
        kinds.append(verdict.kind)
    assert kinds[-1] == "stuck"
    detector.reset()
    frame = scene.render(0.0, 99)
    report = pipeline.process(frame, 2.0)
    horizon = None if report.horizon is None else report.horizon.row
    assert detector.update(2.0, report.signature, horizon, report.regions).kind == "unknown"


def test_detector_bad_parameters() -> None:
    with pytest.raises(wheelleg.ConfigError):
        wheelleg.ImmobilityDetector(tau=0.0)
    with pytest.raises(wheelleg.ConfigError):
        wheelleg.ImmobilityDetector(alpha=float("nan"))


def test_pipeline_with_a_camera_model_reports_metres(scene: wheelleg.SyntheticScene) -> None:
    camera = wheelleg.CameraModel.thesis(200, 150)
    pipeline = wheelleg.Pipeline(tau=1.0, camera=camera)
    plain = wheelleg.Pipeline(tau=1.0)
    with_camera = without = None
    for i in range(15):
        frame = scene.render(0.0, i)
        with_camera = pipeline.process(frame, i / 8.0).verdict.evidence
        without = plain.process(frame, i / 8.0).verdict.evidence
    assert with_camera is not None
    assert without is not None
    assert with_camera["median_motion_px"] is not None
    assert with_camera["median_motion_m"] is not None
    assert with_camera["median_motion_m"] >= 0.0
    assert without["median_motion_m"] is None


def test_threads_processing_at_once_give_the_serial_results() -> None:
    """The GIL is released inside the kernels: two threads at once must not disturb each other."""
    import threading

    scenes = [wheelleg.synth_scene(320, 240, seed=s) for s in (1, 2)]
    sequences = [[sc.render(0.02 * i, i) for i in range(40)] for sc in scenes]

    def run_one(seq: list[np.ndarray]) -> list[dict[str, object]]:
        pipeline = wheelleg.Pipeline(tau=1.0)
        return [pipeline.process(f, i / 8.0).to_dict() for i, f in enumerate(seq)]

    serial = [run_one(seq) for seq in sequences]
    results: list[list[dict[str, object]]] = [[], []]

    def target(slot: int) -> None:
        results[slot] = run_one(sequences[slot])

    threads = [threading.Thread(target=target, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == serial
    assert serial[0] != serial[1]


def _rock_and_faint_patch() -> np.ndarray:
    """Uniform ground (190) with a dark rock (contrast 0.6) and a faint patch (contrast 0.21,
    under the landmark threshold 0.8 * 190 = 152 but fainter than the default 0.25 limit)."""
    frame = np.full((150, 200), 190, dtype=np.uint8)
    frame[40:52, 30:42] = 76
    frame[60:72, 120:132] = 150
    return frame


@pytest.mark.parametrize(("contrast", "kept", "faint"), [(0.25, 1, 1), (0.0, 2, 0), (0.2, 2, 0)])
def test_faint_landmarks_are_left_out_by_contrast(contrast: float, kept: int, faint: int) -> None:
    frame = _rock_and_faint_patch()
    pipeline = wheelleg.Pipeline(tau=1.0, min_landmark_contrast=contrast)
    report = None
    for i in range(12):
        report = pipeline.process(frame, i / 8.0)
    assert report is not None
    assert len(report.regions) == 2  # both are landmark regions of the mask
    evidence = report.verdict.evidence
    assert evidence["landmarks_current"] == kept
    assert evidence["landmarks_faint"] == faint
    assert report.verdict.kind == "stuck"


def test_the_detector_alone_takes_the_contrast_limit_by_keyword() -> None:
    frame = _rock_and_faint_patch()
    counts = []
    for contrast in (0.25, 0.0):
        pipeline = wheelleg.Pipeline()
        detector = wheelleg.ImmobilityDetector(tau=1.0, min_landmark_contrast=contrast)
        verdict = None
        for i in range(12):
            report = pipeline.process(frame, i / 8.0)
            horizon = None if report.horizon is None else report.horizon.row
            verdict = detector.update(i / 8.0, report.signature, horizon, report.regions)
        assert verdict is not None
        counts.append(verdict.evidence["landmarks_current"])
    assert counts == [1, 2]


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_bad_contrast_limits_are_config_errors(bad: float) -> None:
    with pytest.raises(wheelleg.ConfigError, match="min_landmark_contrast"):
        wheelleg.ImmobilityDetector(min_landmark_contrast=bad)
    with pytest.raises(wheelleg.ConfigError, match="min_landmark_contrast"):
        wheelleg.Pipeline(min_landmark_contrast=bad)
