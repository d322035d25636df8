"""Type stubs of ``wheelleg._native``, the Rust extension module (crate ``wheelleg-py``)."""

import os
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from types import TracebackType
from typing import Any, final

import numpy as np
import numpy.typing as npt
from typing_extensions import Self

from . import emulator as emulator

__version__: str

# ----------------------------------------------------------------------------------- errors

class WheellegError(Exception):
    """Base class of every error raised by wheelleg."""

class FrameError(WheellegError, ValueError):
    """A frame is unusable (dtype, dimensions, empty, negative or column strides, sizes)."""

class ConfigError(WheellegError, ValueError):
    """A parameter, limit, gait or rover configuration is invalid."""

class DeviceError(WheellegError, OSError):
    """A servo or motor controller failed."""

class DeviceTimeout(DeviceError, TimeoutError):
    """A device did not answer in time, after every attempt."""

class DeviceDisconnected(DeviceError, ConnectionError):
    """The device's port is gone: reopen it."""

class ChecksumError(DeviceError):
    """A device's reply had a wrong checksum or CRC."""

# ----------------------------------------------------------------------------------- vision

_Frame = npt.NDArray[np.uint8]
_Mask = npt.NDArray[np.uint8] | npt.NDArray[np.bool_]
_Labels = npt.NDArray[np.uint32]
_Targets = Mapping[int, int] | Iterable[tuple[int, int]]
_Limits = Mapping[int, tuple[int, int]]
_PoseTuple = tuple[str, dict[int, int], float]

@final
class GroundSignature:
    """Mean and population standard deviation of a frame's ground window (Eq. 2-3)."""

    def __new__(cls, mean: float, std: float, count: int = 0) -> GroundSignature:
        """A signature built by hand: ``mean`` in [0, 255], ``std`` finite and >= 0, ``count``
        the window's pixels."""
    @property
    def mean(self) -> float: ...
    @property
    def std(self) -> float: ...
    @property
    def count(self) -> int: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...

@final
class Horizon:
    """The horizon row (thesis Figure 7) and how many of its pixels met the criterion."""

    @property
    def row(self) -> int: ...
    @property
    def count(self) -> int: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...
    def __hash__(self) -> int: ...

@final
class Region:
    """One region: area, inclusive bounding box, centroid and mean grey level."""

    @property
    def area(self) -> int: ...
    @property
    def bbox(self) -> tuple[int, int, int, int]: ...
    @property
    def centroid(self) -> tuple[float, float]: ...
    @property
    def mean(self) -> float: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...

@final
class Regions:
    """A table of regions with read-only numpy columns; ``regions[i]`` builds one Region."""

    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Region]: ...
    def __getitem__(self, key: int, /) -> Region: ...
    @property
    def area(self) -> npt.NDArray[np.uint64]: ...
    @property
    def x0(self) -> npt.NDArray[np.uint32]: ...
    @property
    def y0(self) -> npt.NDArray[np.uint32]: ...
    @property
    def x1(self) -> npt.NDArray[np.uint32]: ...
    @property
    def y1(self) -> npt.NDArray[np.uint32]: ...
    @property
    def cx(self) -> npt.NDArray[np.float64]: ...
    @property
    def cy(self) -> npt.NDArray[np.float64]: ...
    @property
    def mean(self) -> npt.NDArray[np.float64]: ...
    def to_list(self) -> list[dict[str, Any]]: ...

def ground_signature(frame: _Frame, rows: int | None = None) -> GroundSignature:
    """The ground signature of the bottom ``rows`` rows (None: the bottom sixth)."""

def find_horizon(
    frame: _Frame,
    signature: GroundSignature,
    mu1: float = 0.5,
    mu2: float = 0.8,
    criterion: str = "darker",
    k: float = 2.0,
) -> Horizon | None:
    """The lowest row where at least ``mu1 * width`` pixels meet the criterion, or None."""

def landmark_mask(
    frame: _Frame, signature: GroundSignature, horizon_row: int | None, mu2: float = 0.8
) -> _Frame:
    """255 where a pixel below the horizon is at most ``mu2 * A_g``, else 0."""

def landmark_display(
    frame: _Frame, signature: GroundSignature, horizon_row: int | None, mu2: float = 0.8
) -> _Frame:
    """The thesis's Figure 8d: backdrop 100, landmarks 0, ground ``round(A_g)``."""

def horizon_display(frame: _Frame, horizon_row: int | None) -> _Frame:
    """The thesis's Figure 8c: rows up to the horizon grey 100, the ground as in ``frame``."""

def connected_components(
    mask: _Mask, intensity: _Frame, min_area: int = 1, labels: bool = False
) -> tuple[Regions, _Labels | None]:
    """8-connected components of ``mask`` with the mean of ``intensity`` over each."""

def grow_regions(
    frame: _Frame, first_row: int = 0, beta: int = 5, min_area: int = 1, labels: bool = False
) -> tuple[Regions, _Labels | None]:
    """The thesis's seeded region growing over rows ``first_row..``."""

def to_gray(image: npt.NDArray[np.uint8], format: str) -> _Frame:
    """Grey levels of an rgb/bgr/rgba/bgra ``(H, W, C)`` or yuyv image."""

def resize_area(frame: _Frame, width: int, height: int) -> _Frame:
    """``frame`` resized by exact area averaging."""

def denoise(frame: _Frame, kind: str, out: _Frame | None = None) -> _Frame:
    """``frame`` filtered by ``kind`` (off, box3, gauss3, median3, gauss5): new, or into ``out``."""

def noise_sigma(frame: _Frame, first_row: int = 0) -> float | None:
    """The sensor noise (standard deviation) of rows ``first_row..`` of ``frame``."""

# ------------------------------------------------------------------- camera, detector, pipeline

@final
class CameraModel:
    """A pinhole camera with mount height and downward tilt (thesis Eq. 4-6)."""

    def __new__(
        cls, width: int, height: int, hfov_deg: float, height_m: float, tilt_deg: float
    ) -> CameraModel:
        """A ``width`` x ``height`` camera with a horizontal field of view ``hfov_deg``
        (degrees), its lens ``height_m`` metres above the ground, tilted ``tilt_deg`` degrees
        down."""
    @staticmethod
    def thesis(width: int, height: int) -> CameraModel:
        """The thesis's camera mount (9.4 in high, tilted 38.81 degrees, 50 degrees of field of
        view assumed) at ``width`` x ``height``."""
    def pixel_to_ground(self, u: float, v: float) -> tuple[float, float] | None: ...
    def ground_to_pixel(self, x: float, y: float) -> tuple[float, float] | None: ...
    @property
    def horizon_row(self) -> float: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def hfov_deg(self) -> float: ...
    @property
    def height_m(self) -> float: ...
    @property
    def tilt_deg(self) -> float: ...
    @property
    def intrinsics(self) -> tuple[float, float, float, float]: ...

@final
class Verdict:
    """The detector's conclusion on one frame (``"moving"``, ``"stuck"``, ``"unknown"``)."""

    def __new__(cls, kind: str, timestamp: float) -> Verdict:
        """A verdict without evidence (for driving a ``ReconfigController`` by hand): ``kind``
        is ``"moving"``, ``"stuck"`` or ``"unknown"``, for the frame taken at ``timestamp``
        (seconds)."""
    @property
    def kind(self) -> str: ...
    @property
    def timestamp(self) -> float: ...
    @property
    def reason(self) -> str | None: ...
    @property
    def evidence(self) -> dict[str, Any]: ...
    def to_dict(self) -> dict[str, Any]: ...

@final
class ImmobilityDetector:
    """The immobility detector (thesis Section 2.2)."""

    def __new__(
        cls,
        tau: float = 5.0,
        alpha: float = 2.0,
        horizon_tolerance: float = 2.0,
        landmark_tolerance: float = 2.0,
        match_radius: float = 12.0,
        min_area_ratio: float = 0.5,
        min_landmark_area: int = 10,
        max_landmarks: int = 16,
        max_unmatched_landmarks: int = 2,
        require_landmarks: bool = False,
        history_len: int = 64,
        camera: CameraModel | None = None,
        *,
        min_landmark_contrast: float = 0.25,
    ) -> ImmobilityDetector:
        """A detector; defaults are the thesis's values but for ``max_unmatched_landmarks`` and
        ``min_landmark_contrast``, measured on the digital twin. Bad values raise
        ``ConfigError``.

        - ``tau``: seconds back to the frame compared (thesis: 5).
        - ``alpha``: the largest change of the ground mean ``A_g`` (grey levels) that still
          counts as no movement (criterion 1).
        - ``horizon_tolerance``: rows the horizon may move and still count as unmoved
          (criterion 2).
        - ``landmark_tolerance``: pixels a matched landmark's centroid may move and still count
          as unmoved (criterion 3).
        - ``match_radius``: the largest centroid distance (pixels) at which landmarks of the two
          frames may be paired; ``min_area_ratio``: the smallest ``min(area) / max(area)`` of a
          pair.
        - ``min_landmark_area``: landmark regions smaller than this (pixels) are ignored;
          ``max_landmarks``: how many of the largest are compared (1-64).
        - ``max_unmatched_landmarks``: landmarks without a partner criterion 3 tolerates once a
          pair matched (thesis: 0).
        - ``min_landmark_contrast``: a region counts as a landmark only if its mean grey is at
          most ``(1 - min_landmark_contrast) * A_g``, in [0, 1] (thesis: 0).
        - ``require_landmarks``: a scene with a horizon but no landmark is ``"unknown"`` rather
          than judged by the horizon alone.
        - ``history_len``: frame summaries kept to span ``tau`` (2-65536).
        - ``camera``: a ``CameraModel``, to report landmark motion in metres.
        """
    def update(
        self,
        timestamp: float,
        signature: GroundSignature,
        horizon_row: int | None,
        regions: Regions | None = None,
    ) -> Verdict: ...
    def reset(self) -> None: ...
    @property
    def tau(self) -> float: ...
    @property
    def alpha(self) -> float: ...
    @property
    def stored(self) -> int: ...

@final
class FrameReport:
    """What ``Pipeline.process`` found in one frame."""

    @property
    def timestamp(self) -> float: ...
    @property
    def signature(self) -> GroundSignature: ...
    @property
    def horizon(self) -> Horizon | None: ...
    @property
    def landmark_pixels(self) -> int: ...
    @property
    def regions(self) -> Regions: ...
    @property
    def verdict(self) -> Verdict: ...
    def to_dict(self) -> dict[str, Any]: ...

@final
class Pipeline:
    """The whole per-frame pipeline, reusing its buffers."""

    def __new__(
        cls,
        *,
        mu1: float = 0.5,
        mu2: float = 0.8,
        criterion: str = "darker",
        k: float = 2.0,
        ground_rows: int | None = None,
        landmark_mu2: float | None = None,
        beta: int = 5,
        min_area: int = 1,
        tau: float = 5.0,
        alpha: float = 2.0,
        horizon_tolerance: float = 2.0,
        landmark_tolerance: float = 2.0,
        match_radius: float = 12.0,
        min_area_ratio: float = 0.5,
        min_landmark_area: int = 10,
        max_landmarks: int = 16,
        max_unmatched_landmarks: int = 2,
        min_landmark_contrast: float = 0.25,
        require_landmarks: bool = False,
        history_len: int = 64,
        camera: CameraModel | None = None,
        want_labels: bool = False,
        want_display: bool = False,
        denoise: str | None = None,
        denoise_min_std: float = 0.14,
        denoise_min_noise: float = 0.08,
    ) -> Pipeline:
        """A pipeline. Bad values raise ``ConfigError``.

        - ``mu1``, ``mu2``, ``criterion``, ``k``: the horizon (thesis Figure 7, as
          ``find_horizon``): the lowest row where at least ``mu1 * width`` pixels meet the
          criterion (``"darker"``: ``A_g (1 - mu2) < p < A_g - s_g``; ``"differs"``: ``p``
          outside ``A_g +- k s_g``), ``A_g`` and ``s_g`` being the ground window's mean and
          standard deviation.
        - ``ground_rows``: the ground window, the bottom rows (None: the bottom sixth).
        - ``landmark_mu2``: the landmark threshold, a landmark pixel being at most
          ``landmark_mu2 * A_g`` (None: ``mu2``).
        - ``beta``: unused by the landmark labelling, accepted for symmetry with
          ``grow_regions``; ``min_area``: the smallest landmark region (pixels).
        - ``tau``, ``alpha``, ``horizon_tolerance``, ``landmark_tolerance``, ``match_radius``,
          ``min_area_ratio``, ``min_landmark_area``, ``max_landmarks``,
          ``max_unmatched_landmarks``, ``min_landmark_contrast``, ``require_landmarks``,
          ``history_len``, ``camera``: the detector, as ``ImmobilityDetector``.
        - ``want_labels`` / ``want_display``: keep each frame's label image / Figure 8d display
          (``labels()``, ``labels_view()``, ``landmark_display()``).
        - ``denoise``: None or ``"off"`` (the thesis: no filter), or a filter (``"box3"``,
          ``"gauss3"``, ``"median3"``, ``"gauss5"``, as ``denoise()``) run on the frames whose
          raw ground window is noisy: its standard deviation ``s_g`` at least
          ``denoise_min_std`` times ``A_g``, and then the sensor noise (``noise_sigma`` of the
          ground window) at least ``denoise_min_noise`` times ``A_g``. The defaults (0.14,
          0.08) are the rule measured on the twin (a 3x3 box on its 5 % light, never on 50 % and
          100 %); both 0 filter every frame.
        """
    def process(self, frame: _Frame, timestamp: float) -> FrameReport: ...
    def reset_detector(self) -> None: ...
    def landmark_mask(self, out: _Frame | None = None) -> _Frame | None:
        """The last frame's mask: a new array, or copied into ``out`` (returned)."""
    def landmark_display(self, out: _Frame | None = None) -> _Frame | None:
        """The last frame's display: a new array, or copied into ``out`` (returned)."""
    def labels(self, out: _Labels | None = None) -> _Labels | None:
        """The last frame's labels: a new array, or copied into ``out`` (returned)."""
    def labels_view(self) -> _Labels | None:
        """The last frame's labels, read-only; the next frame never changes them."""
    @property
    def denoise(self) -> str: ...
    def last_report(self) -> FrameReport | None: ...

@final
class SyntheticScene:
    """A seeded synthetic terrain scene."""

    def render(self, offset: float = 0.0, frame_seed: int = 0) -> _Frame: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def horizon_row(self) -> int | None: ...
    @property
    def rocks(self) -> int: ...

def synth_scene(
    width: int,
    height: int,
    seed: int = 0,
    *,
    horizon_row: int | None = None,
    backdrop: bool = True,
    featureless: bool = False,
    ground_level: int | None = None,
    ground_noise: float | None = None,
    sky_level: int | None = None,
    rock_level: int | None = None,
    rocks: int | None = None,
    sensor_noise: float | None = None,
    gain: float | None = None,
) -> SyntheticScene:
    """A seeded synthetic scene of ``width`` x ``height`` pixels."""

# ---------------------------------------------------------------------------------- devices

class _Device:
    """What every device class has (stub only: no such base class at runtime)."""

    @property
    def port(self) -> str: ...
    @property
    def closed(self) -> bool: ...
    def close(self) -> None: ...
    def __enter__(self) -> Self: ...

class _ServoController(_Device):
    """The methods ``Ssc32`` and ``Maestro`` share (stub only)."""

    def group_move(self, targets: _Targets, duration_s: float = 0.0) -> None: ...
    def is_moving(self) -> bool: ...
    def positions(self, channels: Iterable[int]) -> list[int]: ...
    def relax(self, channels: Iterable[int]) -> None: ...
    def send_home_pose(self) -> None: ...
    @property
    def limits(self) -> dict[int, tuple[int, int]]: ...
    def __exit__(
        self,
        _exc_type: type[BaseException] | None = None,
        _exc: BaseException | None = None,
        _tb: TracebackType | None = None,
    ) -> bool: ...

class _MotorController(_Device):
    """The methods ``RoboClaw`` and ``Sabertooth`` share (stub only)."""

    def set_duty(self, left: float, right: float) -> None: ...
    def set_speed(self, left: int, right: int) -> None: ...
    def stop(self) -> None: ...
    def encoders(self) -> tuple[int, int]: ...
    def speeds(self) -> tuple[int, int]: ...
    def battery_volts(self) -> float: ...
    def __exit__(
        self,
        exc_type: type[BaseException] | None = None,
        _exc: BaseException | None = None,
        _tb: TracebackType | None = None,
    ) -> bool: ...

@final
class Ssc32(_ServoController):
    """A Lynxmotion SSC-32 servo controller on a serial port."""

    def __new__(
        cls,
        port: str,
        baud: int = 9600,
        limits: _Limits | None = None,
        *,
        home: _Targets | None = None,
    ) -> Ssc32:
        """Opens the SSC-32 at ``port`` (e.g. ``"/dev/ttyUSB0"``) at ``baud`` (its jumpers:
        2400, 9600, 38400 or 115200). ``limits``: ``{channel: (min_us, max_us)}`` (None:
        500-2500 us on all 32 channels; a channel missing from a dict is disabled). ``home``:
        the known pose, ``{channel: pulse_us}``."""
    def version(self) -> str: ...

@final
class Maestro(_ServoController):
    """A Pololu Maestro servo controller on a serial port."""

    def __new__(
        cls,
        port: str,
        baud: int = 9600,
        device: int = 12,
        crc: bool = False,
        limits: _Limits | None = None,
        *,
        protocol: str = "compact",
        home: _Targets | None = None,
        multiple_targets: bool = True,
    ) -> Maestro:
        """Opens the Maestro at ``port`` at ``baud``. ``protocol``: ``"compact"`` or
        ``"pololu"`` (addressed to ``device``, its device number: needed when several devices
        share a line); ``crc``: as set on the device. ``limits``: ``{channel: (min_us,
        max_us)}`` (None: 500-2500 us on all 24 channels); ``home``: the known pose,
        ``{channel: pulse_us}``; ``multiple_targets``: send a group move as one "set multiple
        targets" command (False: one "set target" per channel, for the Micro Maestro 6, which
        lacks it)."""
    def errors(self) -> int: ...

@final
class RoboClaw(_MotorController):
    """A Basicmicro RoboClaw motor controller on a serial port."""

    def __new__(
        cls, port: str, baud: int = 38400, address: int = 0x80, timeout_s: float = 1.0
    ) -> RoboClaw:
        """Opens the RoboClaw at ``port`` at ``baud`` (as set on the board), packet serial
        ``address`` 0x80-0x87, and arms its own serial timeout ``timeout_s`` (the motors stop
        when the host is silent that long)."""
    def firmware_version(self) -> str: ...

@final
class Sabertooth(_MotorController):
    """A Dimension Engineering Sabertooth motor driver on a serial port (receive-only)."""

    def __new__(
        cls, port: str, baud: int = 9600, address: int = 128, timeout_s: float = 1.0
    ) -> Sabertooth:
        """Opens the Sabertooth at ``port`` at ``baud`` (2400, 9600, 19200 or 38400),
        packetized serial ``address`` 128-135 (its DIP switches), sends the autobaud byte and
        arms its serial timeout ``timeout_s``."""

# ---------------------------------------------------------------------------------- control

@final
class Gait:
    """A gait: an initial pose and the poses of the leg cycle."""

    @staticmethod
    def builtin(name: str) -> Gait: ...
    @staticmethod
    def builtin_names() -> list[str]: ...
    @staticmethod
    def from_toml(text: str) -> Gait: ...
    @property
    def name(self) -> str: ...
    @property
    def legs(self) -> int: ...
    @property
    def units(self) -> str: ...
    @property
    def poses(self) -> list[_PoseTuple]: ...
    @property
    def phases(self) -> list[str]: ...
    @property
    def initial_pose(self) -> _PoseTuple: ...
    def validate(self, limits: _Limits | None = None) -> None: ...
    def targets(self, pose: int, limits: _Limits | None = None) -> list[tuple[int, int]]: ...
    def initial_targets(self, limits: _Limits | None = None) -> list[tuple[int, int]]: ...

@final
class RoverConfig:
    """A whole rover configuration parsed from TOML."""

    @staticmethod
    def from_toml(text: str) -> RoverConfig: ...
    @property
    def servo(self) -> dict[str, Any]: ...
    @property
    def limits(self) -> dict[int, tuple[int, int]]: ...
    @property
    def motor(self) -> dict[str, Any]: ...
    @property
    def gait(self) -> str: ...
    @property
    def gait_is_file(self) -> bool: ...
    @property
    def camera(self) -> dict[str, Any]: ...
    @property
    def detector(self) -> dict[str, float]: ...
    @property
    def controller(self) -> dict[str, Any]: ...
    def camera_model(self) -> CameraModel: ...
    def load_gait(self, file_contents: str | None = None) -> Gait: ...
    def home_targets(self, gait: Gait) -> list[tuple[int, int]]: ...
    def controller_for(self, gait: Gait) -> ReconfigController: ...

@final
class Action:
    """One thing the reconfiguration controller asks the rover to do."""

    @property
    def kind(self) -> str: ...
    @property
    def speed(self) -> float | None: ...
    @property
    def pose(self) -> int | None: ...
    @property
    def duration_s(self) -> float | None: ...
    @property
    def deployments(self) -> int | None: ...
    @property
    def is_leg_action(self) -> bool: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...

@final
class ReconfigController:
    """The reconfiguration controller (thesis Figure 6), sans-io."""

    def __new__(
        cls,
        gait: Gait,
        max_deployments: int = 8,
        drive_speed: float = 0.5,
        *,
        stop_settle_s: float = 2.0,
        settle_s: float = 2.0,
        leg_cycles_per_deployment: int = 1,
        drive_refresh_s: float = 0.5,
        confirm_stuck_s: float = 4.0,
        escalation_cycles: int = 0,
        restall_window_s: float = 8.0,
        restall_confirm_s: float = 2.0,
        mobility_confirm_s: float = 2.0,
    ) -> ReconfigController:
        """A controller walking with ``gait``. Bad values raise ``ConfigError``.

        - ``max_deployments``: consecutive deployments without regained mobility before giving
          up; ``drive_speed``: the wheel duty in [-1, 1] while driving.
        - ``stop_settle_s``: seconds between stopping the wheels and the first leg pose;
          ``settle_s``: seconds after starting and after a leg cycle during which verdicts are
          ignored.
        - ``leg_cycles_per_deployment``: leg cycles per deployment (the thesis's Java: 3);
          ``escalation_cycles``: a deployment after failed ones plays up to this many more, one
          more per failure.
        - ``drive_refresh_s``: repeat the drive action this often, for the motors' watchdog.
        - ``confirm_stuck_s``: the legs deploy once Stuck verdicts have held this long (0: at
          the first, as the thesis).
        - ``restall_window_s``: Stuck again this soon after the legs retracted (no Moving
          verdict since) is a re-stall, which confirms after ``restall_confirm_s`` (0: off).
        - ``mobility_confirm_s``: after a deployment, Moving verdicts must hold this long, with
          no Stuck or Unknown between them, to count as regained mobility (0: the first).
        """
    def start(self, now: float) -> list[Action]: ...
    def halt(self, now: float) -> list[Action]: ...
    def on_verdict(self, verdict: Verdict) -> list[Action]: ...
    def tick(self, now: float) -> list[Action]: ...
    def on_gait_progress(self, now: float, pose_done: int) -> list[Action]: ...
    @property
    def mode(self) -> str: ...
    @property
    def transitions(self) -> list[dict[str, Any]]: ...
    @property
    def failed_deployments(self) -> int: ...
    @property
    def total_deployments(self) -> int: ...
    @property
    def current_pose(self) -> int | None: ...
    @property
    def params(self) -> dict[str, Any]: ...

# ------------------------------------------------------------------------------ digital twin

@final
class SimConfig:
    """Everything a closed-loop run of the twin needs (defaults: the demo)."""

    def __new__(
        cls,
        course: str = "solid-then-dune",
        *,
        course_toml: str | None = None,
        gait: str | Gait | None = None,
        lighting: int | str | None = None,
        featureless: bool = False,
        seed: int = 1,
        width: int = 200,
        height: int = 150,
        fps: float = 10.0,
        duration_s: float = 240.0,
        stop_past_barriers_m: float | None = ...,
        physics_dt: float = 0.01,
        confirm_stuck_s: float | None = None,
        keep_frames: int | None = None,
        keep_changes: int = 100,
        frame_loss: float = 0.0,
    ) -> SimConfig:
        """A configuration. Bad values raise ``ConfigError`` saying which and why.

        - ``course``: a built-in course (``SimConfig.builtin_courses()``); ``course_toml``: the
          text of a course TOML file instead.
        - ``gait``: a built-in gait's name or a ``Gait`` (None: four-leg); ``lighting``: 5, 50 or
          100 (percent) or ``"glowstick"``, ``"lamp"``, ``"fluorescent"``; ``featureless``:
          ground without texture, rocks or backdrop; ``seed``: the rocks and the sensor noise.
        - ``width``, ``height``, ``fps``: the camera; ``duration_s``: the longest run
          (simulated seconds); ``stop_past_barriers_m``: end once this far past the last dune or
          obstacle (None: run to the time limit); ``physics_dt``: the physics step (seconds).
        - ``confirm_stuck_s``: how long Stuck verdicts must hold before the legs deploy (None:
          rover-sim's default; 0 is the thesis).
        - ``keep_frames``: frame records kept in memory (None: all, for the plots; 0: none, e.g.
          when streaming) and, with a bound, ``keep_changes``: changed frames, events and truly
          stuck intervals kept.
        - ``frame_loss``: the fraction of camera frames lost, in [0, 1) (counted as dropped).
        """
    @staticmethod
    def builtin_courses() -> list[str]: ...
    @property
    def course(self) -> str: ...
    @property
    def course_description(self) -> str: ...
    @property
    def start_x(self) -> float: ...
    @property
    def end_x(self) -> float: ...
    @property
    def zones(self) -> list[dict[str, Any]]: ...
    @property
    def gait(self) -> str: ...
    @property
    def lighting_percent(self) -> int: ...
    @property
    def featureless(self) -> bool: ...
    @property
    def seed(self) -> int: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def fps(self) -> float: ...
    @property
    def duration_s(self) -> float: ...
    @property
    def stop_past_barriers_m(self) -> float | None: ...
    @property
    def physics_dt(self) -> float: ...
    @property
    def confirm_stuck_s(self) -> float: ...
    @property
    def keep_frames(self) -> int | None: ...
    @property
    def keep_changes(self) -> int | None: ...
    @property
    def frame_loss(self) -> float: ...
    @property
    def tau(self) -> float: ...

@final
class SimFrame:
    """One camera frame of a closed-loop run: time, mode, verdict, ground truth."""

    @property
    def time(self) -> float: ...
    @property
    def mode(self) -> str: ...
    @property
    def verdict(self) -> Verdict: ...
    @property
    def verdict_summary(self) -> str: ...
    @property
    def x(self) -> float: ...
    @property
    def speed(self) -> float: ...
    @property
    def truly_stuck(self) -> bool: ...
    @property
    def legs_deployed(self) -> bool: ...
    @property
    def deployments(self) -> int: ...
    @property
    def truth(self) -> dict[str, Any]: ...
    @property
    def actions(self) -> list[dict[str, Any]]: ...
    @property
    def signature(self) -> GroundSignature | None: ...
    @property
    def horizon(self) -> Horizon | None: ...
    @property
    def regions(self) -> Regions | None: ...
    @property
    def frame(self) -> _Frame | None: ...
    def to_dict(self) -> dict[str, Any]: ...

@final
class Detection:
    """The camera frame of the first Stuck verdict and what the pipeline found in it."""

    @property
    def time(self) -> float: ...
    @property
    def x(self) -> float: ...
    @property
    def truth(self) -> dict[str, Any]: ...
    @property
    def frame(self) -> _Frame: ...
    @property
    def landmark_mask(self) -> _Frame: ...
    @property
    def signature(self) -> GroundSignature: ...
    @property
    def horizon(self) -> Horizon | None: ...
    @property
    def regions(self) -> Regions: ...
    @property
    def verdict(self) -> Verdict: ...

@final
class SimResult:
    """What a finished run gives back: timeline, events, stuck intervals, metrics."""

    @property
    def course(self) -> str: ...
    @property
    def gait(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def end_reason(self) -> str: ...
    @property
    def wall_time_s(self) -> float: ...
    @property
    def metrics(self) -> dict[str, Any]: ...
    @property
    def counters(self) -> dict[str, Any]: ...
    def summary(self) -> str: ...
    @property
    def timeline(self) -> dict[str, Any]: ...
    @property
    def frames(self) -> list[SimFrame]: ...
    def changes(self) -> list[SimFrame]: ...
    @property
    def events(self) -> list[dict[str, Any]]: ...
    @property
    def stuck_intervals(self) -> list[dict[str, Any]]: ...
    @property
    def detection(self) -> Detection | None: ...
    def __len__(self) -> int: ...

@final
class ClosedLoop:
    """The twin's closed loop over the emulated devices, stepped frame by frame."""

    def __new__(
        cls, config: SimConfig | None = None, *, stream: str | os.PathLike[str] | None = None
    ) -> ClosedLoop:
        """Builds and starts the loop from ``config`` (default: ``SimConfig()``, the demo); the
        first frame is judged. With ``stream`` (a path), every record is written to that file
        as JSON Lines as the run goes. Raises ``DeviceError`` if a device cannot be opened,
        ``OSError`` if the file cannot be created."""
    def step(self, with_frame: bool = False) -> SimFrame | None: ...
    def latest(self, with_frame: bool = False) -> SimFrame | None: ...
    def run(self) -> SimResult: ...
    def finish(self) -> SimResult: ...
    def close(self) -> None: ...
    def frame(self) -> _Frame: ...
    @property
    def now(self) -> float: ...
    @property
    def mode(self) -> str: ...
    @property
    def end_reason(self) -> str | None: ...
    @property
    def truth(self) -> dict[str, Any]: ...
    @property
    def frames(self) -> int: ...
    @property
    def counters(self) -> dict[str, Any]: ...
    @property
    def wall_time_s(self) -> float: ...
    @property
    def is_open(self) -> bool: ...
    def __enter__(self) -> ClosedLoop: ...
    def __exit__(
        self,
        _exc_type: type[BaseException] | None = None,
        _exc: BaseException | None = None,
        _tb: TracebackType | None = None,
    ) -> bool: ...

def run_sim(
    config: SimConfig | None = None, on_frame: Callable[[SimFrame], object] | None = None
) -> SimResult:
    """Run the closed loop of ``config`` (default: the demo) to the end."""

@final
class ExperimentResult:
    """The rows of the thesis's experiment matrix, one dict per trial."""

    @staticmethod
    def columns() -> list[str]: ...
    @property
    def rows(self) -> list[dict[str, Any]]: ...
    @property
    def retried(self) -> int: ...
    @property
    def wall_time_s(self) -> float: ...
    def to_csv(self) -> str: ...
    def to_markdown(self) -> str: ...
    def summary_markdown(self) -> str: ...
    def __len__(self) -> int: ...
    def __getitem__(self, index: int, /) -> dict[str, Any]: ...

def run_experiment(
    trials: int = 4,
    gaits: Sequence[str] = ...,
    *,
    terrains: Sequence[str] | None = None,
    lights: Sequence[int | str] | None = None,
    threads: int = 2,
    duration_s: float = 180.0,
    first_seed: int = 1,
    width: int = 200,
    height: int = 150,
    fps: float = 10.0,
    retries: int = 2,
) -> ExperimentResult:
    """Run the thesis's experiment matrix (Tables 3 and 4) in the twin."""

__all__ = [
    "__version__",
    "Action",
    "CameraModel",
    "ChecksumError",
    "ConfigError",
    "DeviceDisconnected",
    "DeviceError",
    "DeviceTimeout",
    "FrameError",
    "FrameReport",
    "Gait",
    "GroundSignature",
    "Horizon",
    "ImmobilityDetector",
    "Maestro",
    "Pipeline",
    "ReconfigController",
    "Region",
    "Regions",
    "RoboClaw",
    "RoverConfig",
    "Sabertooth",
    "Ssc32",
    "SyntheticScene",
    "Verdict",
    "WheellegError",
    "connected_components",
    "denoise",
    "emulator",
    "find_horizon",
    "ground_signature",
    "grow_regions",
    "horizon_display",
    "landmark_display",
    "landmark_mask",
    "noise_sigma",
    "resize_area",
    "synth_scene",
    "to_gray",
    "ClosedLoop",
    "Detection",
    "ExperimentResult",
    "SimConfig",
    "SimFrame",
    "SimResult",
    "run_experiment",
    "run_sim",
]
