"""The closed loop on the rover: camera -> pipeline -> verdict -> controller -> wheels and legs.

:func:`run_drive` is ``wheelleg drive``: it reads a rover configuration (TOML), opens the servo
and motor controllers it names (or stand-ins that print the commands, for ``--dry-run``), the
camera, and plays the reconfiguration controller's actions. Ctrl-C (or SIGTERM) stops the motors
and sends the legs to the safe pose (the gait's initial pose: legs folded onto the wheels) before
the ports are closed.

:class:`Driver` is the loop itself, usable from your own code with any frame source.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import FrameType
from typing import Any, Protocol, TextIO

import numpy as np

from wheelleg._native import (
    Action,
    ConfigError,
    DeviceError,
    FrameReport,
    Gait,
    Maestro,
    Pipeline,
    ReconfigController,
    RoboClaw,
    RoverConfig,
    Sabertooth,
    Ssc32,
    resize_area,
)
from wheelleg.sources import Frame, gray_of, open_source

__all__ = [
    "SAFE_POSE_DURATION_S",
    "Driver",
    "DryRunMotors",
    "DryRunServos",
    "MotorLike",
    "ServoLike",
    "load_config",
    "run_drive",
]

#: How long the move to the safe pose takes when stopping, seconds.
SAFE_POSE_DURATION_S = 2.0


class MotorLike(Protocol):
    """What the driver needs of a motor controller (``RoboClaw``, ``Sabertooth``)."""

    def set_duty(self, left: float, right: float) -> None:
        """Drive the left and right wheels at these signed duties, in [-1, 1]."""

    def stop(self) -> None:
        """Stop both wheels."""

    def close(self) -> None:
        """Release the port (idempotent)."""


class ServoLike(Protocol):
    """What the driver needs of a servo controller (``Ssc32``, ``Maestro``)."""

    def group_move(self, targets: Any, duration_s: float = 0.0) -> None:
        """Move every ``(channel, pulse_us)`` target together, over ``duration_s`` seconds."""

    def close(self) -> None:
        """Release the port (idempotent)."""


def _targets_text(targets: Iterable[tuple[int, int]]) -> str:
    return " ".join(f"#{ch}={us}" for ch, us in targets)


class DryRunMotors:
    """Prints motor commands instead of sending them (``wheelleg drive --dry-run``)."""

    def __init__(self, out: TextIO, clock: Any = None) -> None:
        self.out = out
        self.clock = clock
        self.duty = (0.0, 0.0)

    def _say(self, text: str) -> None:
        stamp = f"{self.clock():9.2f} s  " if self.clock is not None else ""
        print(f"{stamp}[dry-run] motors {text}", file=self.out)

    def set_duty(self, left: float, right: float) -> None:
        """Print a duty command."""
        if not (-1.0 <= left <= 1.0 and -1.0 <= right <= 1.0):
            raise ConfigError(f"duty must be in [-1, 1], got ({left}, {right})")
        self.duty = (left, right)
        self._say(f"set_duty({left:+.2f}, {right:+.2f})")

    def stop(self) -> None:
        """Print a stop command."""
        self.duty = (0.0, 0.0)
        self._say("stop()")

    def close(self) -> None:
        """Nothing to close."""


class DryRunServos:
    """Prints servo group moves instead of sending them (``wheelleg drive --dry-run``)."""

    def __init__(self, out: TextIO, clock: Any = None) -> None:
        self.out = out
        self.clock = clock
        self.pulses: dict[int, int] = {}

    def group_move(self, targets: Any, duration_s: float = 0.0) -> None:
        """Print a group move (``{channel: pulse_us}`` or ``[(channel, pulse_us), ...]``)."""
        pairs = sorted(dict(targets).items())
        self.pulses.update(pairs)
        stamp = f"{self.clock():9.2f} s  " if self.clock is not None else ""
        print(
            f"{stamp}[dry-run] servos group_move({_targets_text(pairs)}, {duration_s:.2f} s)",
            file=self.out,
        )

    def close(self) -> None:
        """Nothing to close."""


class Driver:
    """The closed loop: each frame through the pipeline, each verdict to the controller, each
    action to the devices.

    ``safe_pose`` is ``[(channel, pulse_us), ...]`` sent by :meth:`stop_safely` (the gait's
    initial pose). Every action and mode change is logged to ``log`` with its time.
    """

    def __init__(
        self,
        *,
        pipeline: Pipeline,
        controller: ReconfigController,
        gait: Gait,
        limits: dict[int, tuple[int, int]],
        motors: MotorLike,
        servos: ServoLike,
        safe_pose: list[tuple[int, int]],
        log: TextIO,
    ) -> None:
        self.pipeline = pipeline
        self.controller = controller
        self.gait = gait
        self.limits = limits
        self.motors = motors
        self.servos = servos
        self.safe_pose = safe_pose
        self.log = log
        self.now = 0.0
        self.frames = 0
        self.gave_up = False
        self._seen_transitions = 0
        self._pose_names = [name for name, _, _ in gait.poses]

    def _say(self, text: str) -> None:
        print(f"{self.now:9.2f} s  {text}", file=self.log)
        self.log.flush()

    def _log_transitions(self) -> None:
        transitions = self.controller.transitions
        for t in transitions[self._seen_transitions :]:
            self._say(f"mode {t['from']} -> {t['to']} ({t['cause']})")
        self._seen_transitions = len(transitions)

    def start(self, now: float) -> None:
        """Start driving at ``now`` (the time of the first frame)."""
        self.now = now
        self.execute(self.controller.start(now))

    def on_frame(self, timestamp: float, gray: np.ndarray) -> FrameReport:
        """Process one grey frame taken at ``timestamp`` and carry out what follows."""
        self.now = timestamp
        self.frames += 1
        report = self.pipeline.process(gray, timestamp)
        actions = list(self.controller.on_verdict(report.verdict))
        actions += self.controller.tick(timestamp)
        self.execute(actions)
        return report

    def execute(self, actions: Iterable[Action]) -> None:
        """Carry out the controller's actions, in order."""
        for action in actions:
            kind = action.kind
            if kind == "drive":
                speed = float(action.speed or 0.0)
                self.motors.set_duty(speed, speed)
            elif kind == "stop_wheels":
                self._say("stop the wheels")
                self.motors.stop()
            elif action.is_leg_action and action.pose is not None:
                name = self._pose_names[action.pose]
                duration = float(action.duration_s or 0.0)
                self._say(f"{kind.replace('_', ' ')}: pose {action.pose} '{name}' ({duration:g} s)")
                self.servos.group_move(self.gait.targets(action.pose, self.limits), duration)
            elif kind == "reset_detector":
                self.pipeline.reset_detector()
            elif kind == "give_up":
                self.motors.stop()
                self.gave_up = True
                self._say(
                    f"gave up after {action.deployments} deployments without regaining "
                    "mobility: progress discontinued"
                )
        self._log_transitions()

    def stop_safely(self) -> None:
        """Stop the motors, then send the legs to the safe pose; best effort on each device.

        Raises the first :class:`~wheelleg.DeviceError` met, after trying both devices.
        """
        failure: DeviceError | None = None
        try:
            self.execute(self.controller.halt(self.now))  # stops the wheels unless halted
            stopped = self.controller.mode == "halted"
        except (ConfigError, DeviceError) as exc:
            failure = exc if isinstance(exc, DeviceError) else None
            stopped = False
        if not stopped:
            try:
                self.motors.stop()
            except DeviceError as exc:
                failure = failure or exc
        try:
            self.servos.group_move(self.safe_pose, SAFE_POSE_DURATION_S)
        except DeviceError as exc:
            failure = failure or exc
        self._say("motors stopped, legs sent to the safe pose")
        if failure is not None:
            raise failure


def load_config(path: str | os.PathLike[str]) -> tuple[RoverConfig, Gait]:
    """Read a rover configuration and its gait (a built-in name, or a TOML file relative to the
    configuration's folder). Problems raise :class:`~wheelleg.ConfigError` naming the file."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        hint = ""
        if isinstance(exc, FileNotFoundError):
            hint = (
                " (a commented configuration to start from is crates/rover-hal/examples/rover.toml"
                " in the wheelleg sources)"
            )
        raise ConfigError(
            f"cannot read the configuration {file}: {exc.strerror or exc}{hint}"
        ) from exc
    try:
        config = RoverConfig.from_toml(text)
    except ConfigError as exc:
        raise ConfigError(f"{file}: {exc}") from exc
    gait_text = None
    if config.gait_is_file:
        gait_path = Path(config.gait)
        if not gait_path.is_absolute():
            gait_path = file.parent / gait_path
        try:
            gait_text = gait_path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(
                f"{file}: cannot read the gait file {gait_path}: {exc.strerror or exc}"
            ) from exc
    try:
        gait = config.load_gait(gait_text)
    except ConfigError as exc:
        raise ConfigError(f"{file}: {exc}") from exc
    return config, gait


def _open_servos(config: RoverConfig, home: list[tuple[int, int]]) -> ServoLike:
    servo = config.servo
    home_dict = dict(home)
    if servo["kind"] == "maestro":
        device = servo["device"] if servo["device"] is not None else 12
        return Maestro(
            servo["port"], servo["baud"], device=device, limits=config.limits, home=home_dict
        )
    return Ssc32(servo["port"], servo["baud"], config.limits, home=home_dict)


def _open_motors(config: RoverConfig) -> MotorLike:
    motor = config.motor
    kind = RoboClaw if motor["kind"] == "roboclaw" else Sabertooth
    return kind(
        motor["port"], motor["baud"], address=motor["address"], timeout_s=motor["serial_timeout_s"]
    )


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Treat SIGTERM like Ctrl-C while the loop runs (main thread only)."""

    def handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _paced(frames: Iterable[Frame], realtime: bool) -> Iterator[Frame]:
    """The frames, delayed to their timestamps when ``realtime`` (replaying a recording)."""
    start: float | None = None
    for frame in frames:
        if realtime:
            if start is None:
                start = time.monotonic() - frame.timestamp
            delay = start + frame.timestamp - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        yield frame


def run_drive(
    config_path: str | os.PathLike[str],
    *,
    camera: str | None = None,
    dry_run: bool = False,
    fps: float | None = None,
    max_frames: int | None = None,
    realtime: bool = False,
    denoise: str | None = None,
    out: TextIO | None = None,
    err: TextIO | None = None,
) -> int:
    """``wheelleg drive``: the closed loop from a rover configuration; the exit code.

    ``camera`` overrides the configuration's ``[camera] source`` (default camera 0). Returns 0
    when the source ends or ``max_frames`` are done, 1 when the controller gave up, 130 on
    Ctrl-C; configuration problems raise :class:`~wheelleg.ConfigError` and device failures
    :class:`~wheelleg.DeviceError` (after the safe stop). ``denoise`` is the pipeline's
    denoising filter (:class:`~wheelleg.Pipeline`'s ``denoise``; None: off).
    """
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    config, gait = load_config(config_path)
    mount = config.camera
    detector = config.detector
    pipeline = Pipeline(
        tau=detector["tau_s"],
        alpha=detector["alpha"],
        camera=config.camera_model(),
        denoise=denoise,
    )
    controller = config.controller_for(gait)
    limits = config.limits
    home = config.home_targets(gait)
    safe_pose = gait.initial_targets(limits)
    source_spec = camera or mount["source"] or "0"
    size = (mount["width"], mount["height"])
    clock_box = [0.0]

    def clock() -> float:
        return clock_box[0]

    with contextlib.ExitStack() as stack:
        if dry_run:
            motors: MotorLike = DryRunMotors(out, clock)
            servos: ServoLike = DryRunServos(out, clock)
        else:
            servos = _open_servos(config, home)
            stack.callback(servos.close)
            motors = _open_motors(config)
            stack.callback(motors.close)
        source = stack.enter_context(open_source(source_spec, fps=fps))
        driver = Driver(
            pipeline=pipeline,
            controller=controller,
            gait=gait,
            limits=limits,
            motors=motors,
            servos=servos,
            safe_pose=safe_pose,
            log=out,
        )
        print(
            f"wheelleg drive: gait '{gait.name}', camera {source.name}, "
            f"frames at {size[0]}x{size[1]}" + (" (dry run)" if dry_run else ""),
            file=out,
        )
        servos.group_move(home, 0.0)  # the known pose, untimed, before any timed move
        interrupted = False
        started = False
        try:
            with _sigterm_as_interrupt():
                for frame in _paced(source, realtime):
                    if max_frames is not None and driver.frames >= max_frames:
                        break
                    clock_box[0] = frame.timestamp
                    if not started:
                        driver.start(frame.timestamp)
                        started = True
                    gray = gray_of(frame.image)
                    if (gray.shape[1], gray.shape[0]) != size:
                        gray = resize_area(gray, size[0], size[1])
                    driver.on_frame(frame.timestamp, gray)
                    if driver.gave_up:
                        break
        except KeyboardInterrupt:
            interrupted = True
            print("wheelleg drive: interrupted", file=err)
        finally:
            driver.stop_safely()
        print(
            f"{driver.frames} frames, {controller.total_deployments} deployments, "
            f"final mode {controller.mode}",
            file=out,
        )
    if interrupted:
        return 130
    return 1 if driver.gave_up else 0
