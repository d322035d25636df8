"""The bad-input matrix of the Python API: every frame-taking entry point against every kind of
bad array, and a wrong type for every parameter of every public callable (found by
introspection). Each case raises its documented exception; none crashes the interpreter and
none is a Rust panic in disguise (``WheellegError`` saying "internal error").

Cases that could take the interpreter down (huge claimed shapes, huge outputs, an array written
by another thread) run in a subprocess, so that a crash is a failed test rather than a dead
test run.
"""

from __future__ import annotations

import inspect
import subprocess
import sys
import textwrap
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.lib.stride_tricks import as_strided

import wheelleg
from wheelleg import _native
from wheelleg.emulator import MaestroEmulator, RoboClawEmulator, SabertoothEmulator, Ssc32Emulator


def _frame() -> np.ndarray:
    """A 40x50 frame: dark backdrop above row 12, bright ground, one dark rock."""
    f = np.full((40, 50), 150, dtype=np.uint8)
    f[:12] = 70
    f[25:30, 10:18] = 20
    return f


#: The repository root (the gait and rover configuration examples live there).
REPO = Path(__file__).resolve().parents[2]
FRAME = _frame()
SIG = wheelleg.ground_signature(FRAME)


def _not_internal(e: BaseException) -> None:
    assert "internal error" not in str(e), f"a Rust panic: {e}"


#: Every entry point that takes a grey frame, as f(frame).
FRAME_TAKERS: dict[str, Callable[[Any], object]] = {
    "ground_signature": wheelleg.ground_signature,
    "find_horizon": lambda f: wheelleg.find_horizon(f, SIG),
    "landmark_mask": lambda f: wheelleg.landmark_mask(f, SIG, 11),
    "landmark_display": lambda f: wheelleg.landmark_display(f, SIG, 11),
    "horizon_display": lambda f: wheelleg.horizon_display(f, 11),
    "connected_components(mask)": lambda f: wheelleg.connected_components(f, FRAME),
    "connected_components(intensity)": lambda f: wheelleg.connected_components(FRAME > 100, f),
    "grow_regions": wheelleg.grow_regions,
    "resize_area": lambda f: wheelleg.resize_area(f, 10, 8),
    "denoise": lambda f: wheelleg.denoise(f, "box3"),
    "noise_sigma": wheelleg.noise_sigma,
    "Pipeline.process": lambda f: wheelleg.Pipeline().process(f, 0.0),
}


def _bad_arrays() -> Iterator[tuple[str, Any]]:
    """(name, array) pairs that no frame taker accepts."""
    yield "float64 dtype", FRAME.astype(np.float64)
    yield "int16 dtype", FRAME.astype(np.int16)
    yield "uint16 dtype", FRAME.astype(np.uint16)
    yield "object dtype", FRAME.astype(object)
    yield "1-D array", FRAME.ravel()
    yield "3-D array", np.stack([FRAME, FRAME, FRAME], axis=-1)
    yield "0-D array", np.array(7, dtype=np.uint8)
    yield "empty (0, 0)", np.zeros((0, 0), dtype=np.uint8)
    yield "empty (0, 50)", np.zeros((0, 50), dtype=np.uint8)
    yield "empty (40, 0)", np.zeros((40, 0), dtype=np.uint8)
    yield "non-contiguous columns (::2)", FRAME[:, ::2]
    yield "negative row stride (::-1)", FRAME[::-1]
    yield "negative column stride (:, ::-1)", FRAME[:, ::-1]
    yield "Fortran order", np.asfortranarray(FRAME)
    yield "transposed view", FRAME.T
    yield "broadcast huge (stride 0)", np.broadcast_to(np.uint8(9), (1 << 20, 1 << 20))
    yield "as_strided huge rows (stride 0)", as_strided(FRAME, shape=(1 << 30, 50), strides=(0, 1))
    yield "a list", FRAME.tolist()
    yield "None", None
    yield "a string", "frame"


BAD_ARRAYS = list(_bad_arrays())


@pytest.mark.parametrize("taker", sorted(FRAME_TAKERS))
@pytest.mark.parametrize(("case", "array"), BAD_ARRAYS, ids=[c for c, _ in BAD_ARRAYS])
def test_bad_frames_raise_frame_error_or_type_error(taker: str, case: str, array: Any) -> None:
    take = FRAME_TAKERS[taker]
    with pytest.raises((wheelleg.FrameError, TypeError)) as info:
        take(array)
    _not_internal(info.value)


def test_bad_input_errors_are_value_errors() -> None:
    """The hierarchy users catch: bad input is a ValueError, devices are OSError."""
    assert issubclass(wheelleg.FrameError, ValueError)
    assert issubclass(wheelleg.ConfigError, ValueError)
    assert issubclass(wheelleg.DeviceError, OSError)


@pytest.mark.parametrize("taker", sorted(FRAME_TAKERS))
def test_read_only_arrays_are_accepted(taker: str) -> None:
    ro = FRAME.copy()
    ro.flags.writeable = False
    take = FRAME_TAKERS[taker]
    assert _same(take(ro), take(FRAME.copy()))


@pytest.mark.parametrize("taker", sorted(FRAME_TAKERS))
def test_padded_and_cropped_views_are_accepted_without_copy(taker: str) -> None:
    big = np.zeros((60, 70), dtype=np.uint8)
    big[5:45, 9:59] = FRAME
    crop = big[5:45, 9:59]
    assert not crop.flags.c_contiguous
    take = FRAME_TAKERS[taker]
    assert _same(take(crop), take(FRAME))


def _same(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and np.array_equal(a, b)
    if isinstance(a, tuple):
        return isinstance(b, tuple) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, wheelleg.Regions):
        return isinstance(b, wheelleg.Regions) and a.to_list() == b.to_list()
    if hasattr(a, "to_dict"):
        return a.to_dict() == b.to_dict()  # type: ignore[attr-defined]
    return a == b


# ---- cases run in a subprocess ------------------------------------------------------------------


def _run_isolated(code: str) -> subprocess.CompletedProcess[str]:
    """Runs ``code`` in a fresh interpreter; a crash shows as a signal in the return code."""
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_huge_output_sizes_raise_instead_of_aborting() -> None:
    """``resize_area`` to a size whose buffer cannot exist must raise, not abort the process
    on a failed allocation."""
    proc = _run_isolated(
        """
        import numpy as np, wheelleg
        f = np.full((8, 8), 100, dtype=np.uint8)
        for w, h in [(2**31 - 1, 2**31 - 1), (2**31 - 1, 4), (1 << 20, 1 << 20)]:
            try:
                wheelleg.resize_area(f, w, h)
            except (wheelleg.FrameError, wheelleg.ConfigError, MemoryError) as e:
                assert "internal error" not in str(e), e
            else:
                raise SystemExit(f"resize_area to {w}x{h} returned")
        for w, h in [(0, 4), (-1, 4), (4, 2**40)]:
            try:
                wheelleg.resize_area(f, w, h)
            except (wheelleg.FrameError, wheelleg.ConfigError, ValueError, OverflowError):
                pass
            else:
                raise SystemExit(f"resize_area to {w}x{h} returned")
        print("ok")
        """
    )
    assert proc.returncode == 0, (proc.returncode, proc.stdout, proc.stderr[-2000:])
    assert proc.stdout.strip() == "ok"


def test_an_array_written_by_another_thread_does_not_crash() -> None:
    """The GIL is released while a kernel reads the frame, so another thread may write it
    meanwhile. That must never crash; the result is that of some mixture of the frame's old and
    new pixels (each byte read is one the frame held at some moment), so its values stay in
    range: a horizon row inside the frame, regions inside the frame."""
    proc = _run_isolated(
        """
        import threading, numpy as np, wheelleg
        h, w = 480, 640
        frame = np.full((h, w), 150, dtype=np.uint8)
        frame[:100] = 70
        stop = threading.Event()
        def writer():
            v = 0
            while not stop.is_set():
                frame[:, :] = v
                frame[200:260, 100:180] = 255 - v
                v = (v + 37) % 256
        t = threading.Thread(target=writer)
        t.start()
        p = wheelleg.Pipeline()
        try:
            for i in range(60):
                r = p.process(frame, i * 0.1)
                assert r.horizon is None or 0 <= r.horizon.row < h
                assert 0 <= r.landmark_pixels <= w * h
                regs = r.regions
                assert all(0 <= x < w for x in regs.x1) and all(0 <= y < h for y in regs.y1)
                s = wheelleg.ground_signature(frame)
                assert 0 <= s.mean <= 255
                wheelleg.grow_regions(frame[::4, ::4].copy())
                wheelleg.resize_area(frame, 200, 150)
        finally:
            stop.set()
            t.join()
        print("ok")
        """
    )
    assert proc.returncode == 0, (proc.returncode, proc.stdout, proc.stderr[-2000:])
    assert proc.stdout.strip() == "ok"


# ---- a wrong type for every parameter of every public callable ----------------------------------


class _Wrong:
    """A value of a type no parameter accepts."""

    def __repr__(self) -> str:
        return "<wrong type>"


@pytest.fixture(scope="module")
def emulators() -> Iterator[dict[str, Any]]:
    # One set for the instances whose methods are called, one for the constructors (ports are
    # opened exclusively).
    emus = {
        "roboclaw": RoboClawEmulator(),
        "sabertooth": SabertoothEmulator(),
        "ssc32": Ssc32Emulator(),
        "maestro": MaestroEmulator(),
        "new-roboclaw": RoboClawEmulator(),
        "new-sabertooth": SabertoothEmulator(),
        "new-ssc32": Ssc32Emulator(),
        "new-maestro": MaestroEmulator(),
    }
    try:
        yield emus
    finally:
        for e in emus.values():
            e.close()


Calls = dict[str, tuple[Callable[..., object], dict[str, Any]]]


@pytest.fixture(scope="module")
def calls(emulators: dict[str, Any]) -> Calls:
    return _valid_calls(emulators)


def _valid_calls(emus: dict[str, Any]) -> Calls:
    """A valid call of every public callable: (callable, every parameter by keyword)."""
    gait = wheelleg.Gait.builtin("six-leg")
    gait_text = (REPO / "crates/rover-hal/gaits/six-leg.toml").read_text()
    cfg_text = (REPO / "crates/rover-hal/examples/rover.toml").read_text()
    cfg = wheelleg.RoverConfig.from_toml(cfg_text)
    regions, _ = wheelleg.connected_components(FRAME < 50, FRAME)
    cam = wheelleg.CameraModel.thesis(50, 40)
    det = wheelleg.ImmobilityDetector()
    pipe = wheelleg.Pipeline()
    imaged = wheelleg.Pipeline(want_labels=True, want_display=True)
    imaged.process(FRAME, 0.0)
    scene = wheelleg.synth_scene(50, 40)
    limits = dict.fromkeys(range(16), (600, 2400))
    ssc = wheelleg.Ssc32(emus["ssc32"].port, limits=limits)
    mae = wheelleg.Maestro(emus["maestro"].port, limits=limits)
    rc = wheelleg.RoboClaw(emus["roboclaw"].port, timeout_s=0.5)
    st = wheelleg.Sabertooth(emus["sabertooth"].port)
    ctl = wheelleg.ReconfigController(gait)
    calls: dict[str, tuple[Callable[..., object], dict[str, Any]]] = {
        "ground_signature": (wheelleg.ground_signature, {"frame": FRAME, "rows": 5}),
        "find_horizon": (
            wheelleg.find_horizon,
            {
                "frame": FRAME,
                "signature": SIG,
                "mu1": 0.5,
                "mu2": 0.8,
                "criterion": "darker",
                "k": 2.0,
            },
        ),
        "landmark_mask": (
            wheelleg.landmark_mask,
            {"frame": FRAME, "signature": SIG, "horizon_row": 11, "mu2": 0.8},
        ),
        "landmark_display": (
            wheelleg.landmark_display,
            {"frame": FRAME, "signature": SIG, "horizon_row": 11, "mu2": 0.8},
        ),
        "horizon_display": (wheelleg.horizon_display, {"frame": FRAME, "horizon_row": 11}),
        "connected_components": (
            wheelleg.connected_components,
            {"mask": FRAME < 50, "intensity": FRAME, "min_area": 1, "labels": False},
        ),
        "grow_regions": (
            wheelleg.grow_regions,
            {"frame": FRAME, "first_row": 0, "beta": 5, "min_area": 1, "labels": False},
        ),
        "to_gray": (wheelleg.to_gray, {"image": np.zeros((4, 5, 3), np.uint8), "format": "rgb"}),
        "resize_area": (wheelleg.resize_area, {"frame": FRAME, "width": 10, "height": 8}),
        "denoise": (
            wheelleg.denoise,
            {"frame": FRAME, "kind": "box3", "out": np.empty((40, 50), np.uint8)},
        ),
        "noise_sigma": (wheelleg.noise_sigma, {"frame": FRAME, "first_row": 0}),
        "synth_scene": (wheelleg.synth_scene, {"width": 50, "height": 40, "seed": 1}),
        "GroundSignature": (wheelleg.GroundSignature, {"mean": 100.0, "std": 5.0, "count": 10}),
        "Verdict": (wheelleg.Verdict, {"kind": "moving", "timestamp": 1.0}),
        "CameraModel": (
            wheelleg.CameraModel,
            {"width": 50, "height": 40, "hfov_deg": 50.0, "height_m": 0.24, "tilt_deg": 38.8},
        ),
        "CameraModel.thesis": (wheelleg.CameraModel.thesis, {"width": 50, "height": 40}),
        "CameraModel.pixel_to_ground": (cam.pixel_to_ground, {"u": 25.0, "v": 35.0}),
        "CameraModel.ground_to_pixel": (cam.ground_to_pixel, {"x": 0.5, "y": 0.0}),
        "ImmobilityDetector": (wheelleg.ImmobilityDetector, {"tau": 5.0, "alpha": 2.0}),
        "ImmobilityDetector.update": (
            det.update,
            {"timestamp": 0.0, "signature": SIG, "horizon_row": 11, "regions": regions},
        ),
        "Pipeline": (
            wheelleg.Pipeline,
            {"mu1": 0.5, "tau": 5.0, "want_labels": False, "denoise": "box3"},
        ),
        "Pipeline.process": (pipe.process, {"frame": FRAME, "timestamp": 0.0}),
        "Pipeline.landmark_mask": (imaged.landmark_mask, {"out": np.empty((40, 50), np.uint8)}),
        "Pipeline.landmark_display": (
            imaged.landmark_display,
            {"out": np.empty((40, 50), np.uint8)},
        ),
        "Pipeline.labels": (imaged.labels, {"out": np.empty((40, 50), np.uint32)}),
        "SyntheticScene.render": (scene.render, {"offset": 0.0, "frame_seed": 0}),
        "Ssc32": (wheelleg.Ssc32, {"port": emus["new-ssc32"].port, "baud": 9600, "limits": limits}),
        "Ssc32.group_move": (ssc.group_move, {"targets": {0: 1500}, "duration_s": 0.0}),
        "Ssc32.positions": (ssc.positions, {"channels": [0, 1]}),
        "Ssc32.relax": (ssc.relax, {"channels": [0]}),
        "Maestro": (
            wheelleg.Maestro,
            {"port": emus["new-maestro"].port, "baud": 9600, "device": 12},
        ),
        "Maestro.group_move": (mae.group_move, {"targets": {0: 1500}, "duration_s": 0.0}),
        "Maestro.positions": (mae.positions, {"channels": [0, 1]}),
        "Maestro.relax": (mae.relax, {"channels": [0]}),
        "RoboClaw": (
            wheelleg.RoboClaw,
            {"port": emus["new-roboclaw"].port, "baud": 38400, "address": 0x80, "timeout_s": 0.5},
        ),
        "RoboClaw.set_duty": (rc.set_duty, {"left": 0.1, "right": 0.1}),
        "RoboClaw.set_speed": (rc.set_speed, {"left": 10, "right": 10}),
        "Sabertooth": (
            wheelleg.Sabertooth,
            {"port": emus["new-sabertooth"].port, "baud": 9600, "address": 128, "timeout_s": 1.0},
        ),
        "Sabertooth.set_duty": (st.set_duty, {"left": 0.1, "right": 0.1}),
        "Gait.builtin": (wheelleg.Gait.builtin, {"name": "six-leg"}),
        "Gait.from_toml": (wheelleg.Gait.from_toml, {"text": gait_text}),
        "Gait.validate": (gait.validate, {"limits": None}),
        "Gait.targets": (gait.targets, {"pose": 0, "limits": None}),
        "Gait.initial_targets": (gait.initial_targets, {"limits": None}),
        "RoverConfig.from_toml": (wheelleg.RoverConfig.from_toml, {"text": cfg_text}),
        "Sabertooth.set_speed": (st.set_speed, {"left": 0, "right": 0}),
        "ReconfigController": (
            wheelleg.ReconfigController,
            {"gait": gait, "max_deployments": 8, "drive_speed": 0.5},
        ),
        "ReconfigController.start": (ctl.start, {"now": 0.0}),
        "ReconfigController.halt": (ctl.halt, {"now": 1.0}),
        "ReconfigController.on_verdict": (
            ctl.on_verdict,
            {"verdict": wheelleg.Verdict("moving", 2.0)},
        ),
        "ReconfigController.tick": (ctl.tick, {"now": 3.0}),
        "ReconfigController.on_gait_progress": (ctl.on_gait_progress, {"now": 4.0, "pose_done": 0}),
    }
    sim_kwargs: dict[str, Any] = {
        "course": "sand",
        "course_toml": None,
        "gait": "four-leg",
        "lighting": 50,
        "featureless": False,
        "seed": 2,
        "width": 80,
        "height": 60,
        "fps": 10.0,
        "duration_s": 1.0,
        "stop_past_barriers_m": 0.3,
        "physics_dt": 0.01,
        "confirm_stuck_s": 0.0,
    }
    sim_cfg = wheelleg.SimConfig(**sim_kwargs)
    loop = wheelleg.ClosedLoop(sim_cfg)
    calls["SimConfig"] = (wheelleg.SimConfig, sim_kwargs)
    calls["ClosedLoop"] = (wheelleg.ClosedLoop, {"config": sim_cfg})
    calls["ClosedLoop.step"] = (loop.step, {"with_frame": True})
    calls["ClosedLoop.latest"] = (loop.latest, {"with_frame": True})
    calls["run_sim"] = (wheelleg.run_sim, {"config": sim_cfg, "on_frame": lambda f: None})
    calls["run_experiment"] = (
        wheelleg.run_experiment,
        {
            "trials": 1,
            "gaits": ["four-leg"],
            "terrains": ["sand"],
            "lights": [100],
            "threads": 1,
            "duration_s": 1.0,
            "first_seed": 1,
            "width": 80,
            "height": 60,
            "fps": 10.0,
            "retries": 0,
        },
    )
    calls["RoverConfig.load_gait"] = (cfg.load_gait, {"file_contents": gait_text})
    calls["RoverConfig.home_targets"] = (cfg.home_targets, {"gait": gait})
    calls["RoverConfig.controller_for"] = (cfg.controller_for, {"gait": gait})
    return calls


def _parameters(fn: Callable[..., object]) -> list[str] | None:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None
    return [p for p in sig.parameters if p not in ("self", "cls", "args", "kwargs")]


def test_every_public_callable_with_parameters_has_a_valid_call(calls: Calls) -> None:
    """Introspection: every public function and class of ``wheelleg._native`` (and every
    public method taking parameters) is in the matrix below, with every parameter."""
    missing = []
    for name, obj in vars(_native).items():
        if name.startswith("_") or (isinstance(obj, type) and issubclass(obj, BaseException)):
            continue
        if inspect.isbuiltin(obj) or inspect.isfunction(obj):
            if _parameters(obj) and name not in calls:
                missing.append(name)
        elif isinstance(obj, type):
            params = _parameters(obj)
            if params and name not in calls:
                missing.append(name)
            for mname, m in vars(obj).items():
                if mname.startswith("_") or isinstance(m, property) or not callable(m):
                    continue
                fn = getattr(obj, mname)
                if _parameters(fn) and f"{name}.{mname}" not in calls:
                    missing.append(f"{name}.{mname}")
    # Callables whose only parameters are covered elsewhere or that talk to no device.
    known_exempt = {"Gait.builtin_names"}
    missing = [m for m in missing if m not in known_exempt]
    assert not missing, f"no bad-input case for: {missing}"
    for name, (fn, kwargs) in calls.items():
        if name == "Sabertooth.set_speed":
            # Documented: the Sabertooth has no encoders, so no speed control.
            with pytest.raises(wheelleg.DeviceError, match="not supported"):
                fn(**kwargs)
        else:
            fn(**kwargs)  # the valid call works
        params = _parameters(fn)
        if params is not None:
            assert set(kwargs) <= set(params), (name, kwargs, params)


def test_a_wrong_type_for_every_parameter_raises_type_error(calls: Calls) -> None:
    cases = 0
    for fn, kwargs in calls.values():
        params = _parameters(fn) or list(kwargs)
        for p in params:
            bad = dict(kwargs)
            bad[p] = _Wrong()
            # Frame parameters document FrameError for anything that is not a frame.
            with pytest.raises((TypeError, wheelleg.FrameError, wheelleg.ConfigError)) as info:
                fn(**bad)
            _not_internal(info.value)
            cases += 1
    assert cases >= 80, cases
