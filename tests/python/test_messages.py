"""Error messages that say what to do: a disabled servo channel, a colour frame where a grey one
is wanted, and frames of the wrong dtype."""

from __future__ import annotations

import time

import numpy as np
import pytest

import wheelleg
from wheelleg.emulator import Ssc32Emulator


def test_a_disabled_servo_channel_says_so_and_how_to_enable_it() -> None:
    limits = {0: (1000, 2000), 1: (1000, 2000)}
    with Ssc32Emulator() as emu, wheelleg.Ssc32(emu.port, limits=limits) as servos:
        time.sleep(0.05)
        before = emu.state()["commands"]
        with pytest.raises(wheelleg.ConfigError) as caught:
            servos.group_move({0: 1500, 5: 1500})
        message = str(caught.value)
        assert "servo channel 5 is disabled (no limits are configured for it)" in message
        assert "nothing was sent" in message
        assert "limits={5: (min_us, max_us)}" in message
        assert "[servo.limits]" in message
        assert "[0, 0]" not in message
        # a channel with limits still names them
        with pytest.raises(wheelleg.ConfigError, match=r"outside its limits \[1000, 2000\] us"):
            servos.group_move({1: 2400})
        time.sleep(0.05)
        assert emu.state()["commands"] == before


def test_following_the_disabled_channel_advice_works() -> None:
    with Ssc32Emulator() as emu, wheelleg.Ssc32(emu.port, limits={5: (1000, 2000)}) as servos:
        servos.group_move({5: 1500})
        deadline = time.monotonic() + 2.0
        while emu.state()["pulses"][5] != 1500 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert emu.state()["pulses"][5] == 1500


def colour_frame() -> np.ndarray:
    frame = np.full((30, 40, 3), 150, dtype=np.uint8)
    frame[:10] = 60
    return frame


def test_a_colour_frame_points_at_to_gray_and_gray_of() -> None:
    pipeline = wheelleg.Pipeline()
    with pytest.raises(wheelleg.FrameError) as caught:
        pipeline.process(colour_frame(), 0.0)
    message = str(caught.value)
    assert "got a 3-D array of shape (30, 40, 3)" in message
    assert 'wheelleg.to_gray(frame, "bgr")' in message
    assert "wheelleg.sources.gray_of(frame)" in message
    # the advice works as written
    report = pipeline.process(wheelleg.to_gray(colour_frame(), "bgr"), 0.0)
    assert report.signature.mean == pytest.approx(150.0)


@pytest.mark.parametrize(
    "call",
    [
        lambda f: wheelleg.ground_signature(f),
        lambda f: wheelleg.resize_area(f, 10, 8),
    ],
    ids=["ground_signature", "resize_area"],
)
def test_other_grey_frame_takers_give_the_colour_hint_too(call: object) -> None:
    with pytest.raises(wheelleg.FrameError, match=r"wheelleg\.to_gray\("):
        call(colour_frame())  # type: ignore[operator]


def test_a_wrong_channel_count_for_to_gray_gets_no_grey_hint() -> None:
    with pytest.raises(wheelleg.FrameError) as caught:
        wheelleg.to_gray(np.zeros((4, 4, 5), np.uint8), "bgr")
    assert "to_gray(" not in str(caught.value)


def test_a_16_bit_frame_is_told_how_to_scale_it_not_to_wrap_it() -> None:
    frame16 = np.full((30, 40), 40000, dtype=np.uint16)
    pipeline = wheelleg.Pipeline()
    with pytest.raises(wheelleg.FrameError) as caught:
        pipeline.process(frame16, 0.0)
    message = str(caught.value)
    assert "got uint16" in message
    assert "(frame >> 8).astype(numpy.uint8)" in message
    assert "would wrap" in message
    assert "(convert with .astype(numpy.uint8))" not in message
    # the advice keeps the grey level (40000 >> 8 = 156); the bare cast would give 64
    assert pipeline.process((frame16 >> 8).astype(np.uint8), 0.0).signature.mean == 156.0
    assert frame16.astype(np.uint8)[0, 0] == 40000 % 256


@pytest.mark.parametrize(
    ("dtype", "advice"),
    [
        (np.int32, "numpy.clip(frame, 0, 255).astype(numpy.uint8)"),
        (np.float32, "numpy.clip(frame, 0, 255).round().astype(numpy.uint8)"),
        (np.float64, "(numpy.clip(frame, 0, 1) * 255).round().astype(numpy.uint8)"),
        (np.bool_, "frame.astype(numpy.uint8) * 255"),
    ],
)
def test_other_dtypes_get_advice_that_keeps_the_grey_levels(dtype: type, advice: str) -> None:
    with pytest.raises(wheelleg.FrameError) as caught:
        wheelleg.Pipeline().process(np.zeros((30, 40), dtype=dtype), 0.0)
    assert advice in str(caught.value)
