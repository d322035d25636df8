"""Dim light from Python: ``Pipeline(denoise_temporal=..., denoise_require_landmarks=...)``.

The filtered frames averaged over frames (terrain-core's ``FrameAverage``) and, on filtered
frames, landmarks required for a verdict (``DenoiseParams::low_light()`` with
``denoise="box3", denoise_temporal=8, denoise_require_landmarks=True``).
"""

from __future__ import annotations

import numpy as np
import pytest

import wheelleg

LOW_LIGHT = {"denoise": "box3", "denoise_temporal": 8, "denoise_require_landmarks": True}


def dim_scene(seed: int, rocks: int = 4) -> np.ndarray:
    """A static dim view (ground 30, a darker backdrop in the top rows, dark rocks), float."""
    rng = np.random.default_rng(seed)
    h, w = 90, 120
    scene = np.full((h, w), 30.0)
    scene[:20] = 10.0
    for _ in range(rocks):
        y, x = int(rng.integers(30, h - 20)), int(rng.integers(0, w - 8))
        scene[y : y + 6, x : x + 8] = 8.0
    return scene


def frame(scene: np.ndarray, seed: int, sigma: float = 6.7) -> np.ndarray:
    """The scene with fresh Gaussian sensor noise."""
    noise = np.random.default_rng(1000 + seed).normal(0.0, sigma, size=scene.shape)
    return np.clip(np.rint(scene + noise), 0, 255).astype(np.uint8)


def test_the_keywords_and_their_defaults() -> None:
    plain = wheelleg.Pipeline(denoise="box3")
    assert (plain.denoise_temporal, plain.denoise_require_landmarks) == (1, False)
    low = wheelleg.Pipeline(**LOW_LIGHT)  # type: ignore[arg-type]
    assert (low.denoise, low.denoise_temporal, low.denoise_require_landmarks) == ("box3", 8, True)


@pytest.mark.parametrize("bad", [0, 3, 12, 128, -8, 2**40])
def test_bad_temporal_frames_are_a_config_error(bad: int) -> None:
    with pytest.raises(wheelleg.ConfigError, match="denoise_temporal must be 1, 2, 4"):
        wheelleg.Pipeline(denoise="box3", denoise_temporal=bad)


def test_the_same_frame_over_and_over_averages_to_itself() -> None:
    """An average of identical frames (and signatures) is the frame: the reports equal the
    single-frame rule's, frame for frame."""
    f = frame(dim_scene(1), 1)
    single = wheelleg.Pipeline(denoise="box3")
    averaged = wheelleg.Pipeline(denoise="box3", denoise_temporal=8)
    for i in range(12):
        assert averaged.process(f, 0.1 * i).to_dict() == single.process(f, 0.1 * i).to_dict()


def test_averaging_removes_the_noise_regions_of_a_static_view() -> None:
    scene = dim_scene(2)
    single = wheelleg.Pipeline(denoise="box3")
    averaged = wheelleg.Pipeline(denoise="box3", denoise_temporal=8)
    first = frame(scene, 0)
    assert averaged.process(first, 0.0).to_dict() == single.process(first, 0.0).to_dict()
    counts_single, counts_averaged = [], []
    for i in range(1, 40):
        f = frame(scene, i)
        counts_single.append(len(single.process(f, 0.1 * i).regions))
        counts_averaged.append(len(averaged.process(f, 0.1 * i).regions))
    # Past the first few frames the average has fewer regions: the rocks, not the noise.
    assert max(counts_averaged[10:]) < min(counts_single[10:])


def test_a_horizon_alone_in_dim_light_is_unknown_with_landmarks_required() -> None:
    """A bare dim floor under a backdrop, held still: the single-frame rule and the average
    read Stuck on the horizon alone; with landmarks required the verdict is Unknown."""
    scene = dim_scene(3, rocks=0)
    kinds: dict[str, set[str]] = {"single": set(), "averaged": set(), "low": set()}
    pipelines = {
        "single": wheelleg.Pipeline(denoise="box3", tau=1.0),
        "averaged": wheelleg.Pipeline(denoise="box3", denoise_temporal=8, tau=1.0),
        "low": wheelleg.Pipeline(**LOW_LIGHT, tau=1.0),  # type: ignore[arg-type]
    }
    for i in range(30):
        f = frame(scene, i)
        for name, p in pipelines.items():
            report = p.process(f, 0.1 * i)
            if i >= 15:
                assert report.horizon is not None
                kinds[name].add(report.verdict.kind)
    assert kinds["averaged"] == {"stuck"}
    assert kinds["low"] == {"unknown"}
    assert "stuck" in kinds["single"]
