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
    """A frame is unusable: wrong dtype or number of dimensions, empty, negative or
    column strides, or a size that does not match.
    """

class ConfigError(WheellegError, ValueError):
    """A parameter, limit, gait or rover configuration is invalid."""

class DeviceError(WheellegError, OSError):
    """A servo or motor controller failed (I/O error, no acknowledgement, unsupported command)."""

class DeviceTimeout(DeviceError, TimeoutError):
    """A device did not answer (completely) before its deadline, after every attempt."""

class DeviceDisconnected(DeviceError, ConnectionError):
    """The device's port is gone (unplugged, broken pipe, end of stream): reopen it."""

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
    """The ground signature of a frame: mean `A_g` and population standard deviation `s_g` of the
    grey levels of its ground window (thesis Eq. 2-3), and the window's pixel count.

    Built by hand from `mean` in [0, 255], `std` finite and >= 0 (`ConfigError` otherwise) and
    `count`, the window's pixels.
    """

    def __new__(cls, mean: float, std: float, count: int = 0) -> GroundSignature: ...
    @property
    def mean(self) -> float:
        """`A_g`: mean grey level of the ground window."""
    @property
    def std(self) -> float:
        """`s_g`: population standard deviation of the ground window."""
    @property
    def count(self) -> int:
        """Number of pixels in the window."""
    def to_dict(self) -> dict[str, Any]:
        """`{mean, std, count}` (JSON-ready)."""
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...

@final
class Horizon:
    """The horizon line: the lowest row where at least `mu1 * width` pixels meet the criterion
    (thesis Figure 7), and how many did. Rows `0..=row` are backdrop, the rest is ground.
    """

    @property
    def row(self) -> int:
        """The horizon row (0 = top)."""
    @property
    def count(self) -> int:
        """Pixels of that row that met the criterion."""
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...
    def __hash__(self) -> int: ...

@final
class Region:
    """One region: its pixel count, bounding box, centroid and mean grey level."""

    @property
    def area(self) -> int:
        """Number of pixels."""
    @property
    def bbox(self) -> tuple[int, int, int, int]:
        """Bounding box `(x0, y0, x1, y1)`, inclusive on both ends, in pixels."""
    @property
    def centroid(self) -> tuple[float, float]:
        """Centroid `(x, y)` in pixels (the mean of the pixel coordinates)."""
    @property
    def mean(self) -> float:
        """Mean grey level of the region's pixels."""
    def to_dict(self) -> dict[str, Any]:
        """The region as a dict of plain numbers (JSON-ready)."""
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...

@final
class Regions:
    """A table of regions: `len(regions)`, numpy columns (`area`, `x0`, `y0`, `x1`, `y1`, `cx`,
    `cy`, `mean`) and `regions[i]` -> `Region`.

    Regions are in the order the kernel gives them: by their first pixel in raster order.
    """

    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Region]: ...
    def __getitem__(self, key: int, /) -> Region: ...
    @property
    def area(self) -> npt.NDArray[np.uint64]:
        """Pixel counts (`uint64`)."""
    @property
    def x0(self) -> npt.NDArray[np.uint32]:
        """Leftmost columns of the bounding boxes (`uint32`)."""
    @property
    def y0(self) -> npt.NDArray[np.uint32]:
        """Top rows of the bounding boxes (`uint32`)."""
    @property
    def x1(self) -> npt.NDArray[np.uint32]:
        """Rightmost columns of the bounding boxes, inclusive (`uint32`)."""
    @property
    def y1(self) -> npt.NDArray[np.uint32]:
        """Bottom rows of the bounding boxes, inclusive (`uint32`)."""
    @property
    def cx(self) -> npt.NDArray[np.float64]:
        """Centroid columns in pixels (`float64`)."""
    @property
    def cy(self) -> npt.NDArray[np.float64]:
        """Centroid rows in pixels (`float64`)."""
    @property
    def mean(self) -> npt.NDArray[np.float64]:
        """Mean grey levels (`float64`)."""
    def to_list(self) -> list[dict[str, Any]]:
        """The regions as a list of dicts of plain numbers (JSON-ready)."""

def ground_signature(frame: _Frame, rows: int | None = None) -> GroundSignature:
    """The ground signature of `frame` over its bottom `rows` rows (default: the bottom sixth)."""

def find_horizon(
    frame: _Frame,
    signature: GroundSignature,
    mu1: float = 0.5,
    mu2: float = 0.8,
    criterion: str = "darker",
    k: float = 2.0,
) -> Horizon | None:
    """The horizon of `frame` (thesis Figure 7) for its ground `signature`, or None when no row
    qualifies. `criterion`: `"darker"` (`A_g (1 - mu2) < p < A_g - s_g`) or `"differs"`
    (`p` outside `A_g +- k s_g`, `k` standard deviations); a row qualifies when at least
    `mu1 * width` pixels meet it (`mu1`, `mu2`: fractions in [0, 1]).
    """

def landmark_mask(
    frame: _Frame, signature: GroundSignature, horizon_row: int | None, mu2: float = 0.8
) -> _Frame:
    """The landmark mask of `frame`: 255 where a pixel below `horizon_row` (None: every row) is at
    most `mu2` times `A_g`, the mean of the ground `signature`, else 0. A new `(H, W)` `uint8`
    array.
    """

def landmark_display(
    frame: _Frame, signature: GroundSignature, horizon_row: int | None, mu2: float = 0.8
) -> _Frame:
    """The thesis's landmark display (Figure 8d) of `frame`: backdrop grey 100 on and above
    `horizon_row` (None: no backdrop), landmarks (pixels at most `mu2` times `A_g`, the mean of
    the ground `signature`) black, the rest of the ground at `round(A_g)`. A new `(H, W)`
    `uint8` array.
    """

def horizon_display(frame: _Frame, horizon_row: int | None) -> _Frame:
    """The horizon-segmented `frame` (thesis Figure 8c): rows 0 to `horizon_row` backdrop grey 100,
    the ground rows as in `frame`. A new `(H, W)` `uint8` array.
    """

def connected_components(
    mask: _Mask, intensity: _Frame, min_area: int = 1, labels: bool = False
) -> tuple[Regions, _Labels | None]:
    """The 8-connected components of `mask` (nonzero = foreground; `uint8` or `bool`), with the
    mean of `intensity` over each; components smaller than `min_area` are dropped. With
    `labels` true also a `(H, W)` `uint32` label image (0 = background, regions from 1).
    """

def grow_regions(
    frame: _Frame, first_row: int = 0, beta: int = 5, min_area: int = 1, labels: bool = False
) -> tuple[Regions, _Labels | None]:
    """The thesis's region growing (Section 2.2) over rows `first_row..` of `frame`: a pixel joins
    a region when 8-connected to it and within `beta` grey levels of its seed; regions smaller
    than `min_area` are dropped (`first_row`: rows above it are left out). With `labels` true
    also a `uint32` label image.
    """

def to_gray(image: npt.NDArray[np.uint8], format: str) -> _Frame:
    """Grey levels of a colour `image`: `"rgb"`/`"bgr"` for `(H, W, 3)`, `"rgba"`/`"bgra"` for
    `(H, W, 4)` (BT.601 luma, 14-bit fixed point as OpenCV), `"yuyv"` for `(H, 2W)` or
    `(H, W, 2)` (the Y bytes), as `format` says. Padded rows are read in place. A new `(H, W)`
    `uint8` array.
    """

def resize_area(frame: _Frame, width: int, height: int) -> _Frame:
    """`frame` resized to `width` x `height` by exact area averaging (every source pixel weighted
    by the area it covers, rounded half up). A new `(height, width)` `uint8` array.
    """

def denoise(frame: _Frame, kind: str, out: _Frame | None = None) -> _Frame:
    """`frame` filtered by `kind` (`"box3"`: 3x3 mean, `"gauss3"`: 3x3 binomial, `"median3"`: 3x3
    median, `"gauss5"`: 5x5 binomial, `"off"`: a copy); edges replicated, means rounded half
    up, every CPU level the same bytes. A new `(H, W)` `uint8` array, or with `out` (a
    writeable C-contiguous `uint8` array of the frame's shape, `frame` itself included) the
    result written into `out`, which is returned.
    """

def noise_sigma(frame: _Frame, first_row: int = 0) -> float | None:
    """The standard deviation of the white sensor noise in the rows of `frame` from `first_row` on
    (Immerkaer's estimator: the mean absolute response to the 3x3 Laplacian difference, times
    `sqrt(pi / 2) / 6`), as the pipeline's denoising rule measures it in the ground window;
    None when fewer than 3 rows or 3 columns remain.
    """

# ------------------------------------------------------------------- camera, detector, pipeline

@final
class CameraModel:
    """A pinhole camera with a mount height and a downward tilt: pixels to metres on the ground
    plane and back (thesis Eq. 4-6).

    A `width` x `height` camera with a horizontal field of view `hfov_deg` (degrees), its lens
    `height_m` metres above the ground, tilted `tilt_deg` degrees down; `ConfigError` for sizes
    or angles it cannot model.
    """

    def __new__(
        cls, width: int, height: int, hfov_deg: float, height_m: float, tilt_deg: float
    ) -> CameraModel: ...
    @staticmethod
    def thesis(width: int, height: int) -> CameraModel:
        """
        The thesis's mount (9.4 in high, tilted 38.81 deg down) at `width` x `height` pixels, with a
        50 deg horizontal field of view (an assumption for the Logitech STX).
        """
    def pixel_to_ground(self, u: float, v: float) -> tuple[float, float] | None:
        """The ground point `(x forward, y left)` in metres seen at pixel `(u, v)` (`u` the column,
        `v` the row), or None at or above the horizon.
        """
    def ground_to_pixel(self, x: float, y: float) -> tuple[float, float] | None:
        """The pixel `(u, v)` where the ground point `(x, y)` (metres; `x` forward, `y` left)
        appears, or None behind the camera.
        """
    @property
    def horizon_row(self) -> float:
        """The image row (fractional) of the horizon of the ground plane."""
    @property
    def width(self) -> int:
        """Image width in pixels."""
    @property
    def height(self) -> int:
        """Image height in pixels."""
    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view in degrees."""
    @property
    def height_m(self) -> float:
        """Lens height above the ground in metres."""
    @property
    def tilt_deg(self) -> float:
        """Downward tilt in degrees."""
    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """Focal lengths `(fx, fy)` and principal point `(cx, cy)` in pixels."""

@final
class Verdict:
    """What the immobility detector concluded about one frame, and why.

    Made by hand, a verdict without evidence (for driving a `ReconfigController` by hand):
    `kind` is `"moving"`, `"stuck"` or `"unknown"`, for the frame taken at `timestamp`
    (seconds).
    """

    def __new__(cls, kind: str, timestamp: float) -> Verdict: ...
    @property
    def kind(self) -> str:
        """`"moving"`, `"stuck"` or `"unknown"`."""
    @property
    def timestamp(self) -> float:
        """Timestamp (seconds, the caller's clock) of the frame judged."""
    @property
    def reason(self) -> str | None:
        """Why the verdict is `"unknown"` (`"no_reference"`, `"featureless"`, `"no_landmarks"`),
        else None.
        """
    @property
    def evidence(self) -> dict[str, Any]:
        """The evidence, a dict: `criteria_held` (list of `"ground"`, `"horizon"`, `"landmarks"`),
        `first_failed`, `reference_age` (s), each criterion's outcome (`"held"`, `"failed"`,
        `"skipped"`) and measure (`ground_change`, `horizon_shift_rows`), landmark counts
        (`landmarks_current`, `landmarks_reference`, `landmarks_matched`, `landmarks_faint`: the
        current frame's regions left out as too faint), `median_motion_px`,
        `max_motion_px`, `median_motion_m` (with a camera) and `reason`.
        """
    def to_dict(self) -> dict[str, Any]:
        """`{kind, timestamp, evidence}` (JSON-ready)."""

@final
class ImmobilityDetector:
    """The immobility detector (thesis Section 2.2): compares each frame with the newest one at
    least `tau` seconds older and says `"moving"`, `"stuck"` or `"unknown"`.

    Timestamps are the caller's (seconds, finite and non-decreasing). Not shareable between
    threads while in use: give each thread its own.

    The defaults are the thesis's values but for `max_unmatched_landmarks` and
    `min_landmark_contrast`, measured on the digital twin. Bad values raise `ConfigError`.

    - `tau`: seconds back to the frame compared (thesis: 5).
    - `alpha`: the largest change of the ground mean `A_g` (grey levels) that still counts as
      no movement (criterion 1; thesis: 2).
    - `horizon_tolerance`: rows the horizon may move and still count as unmoved (criterion 2).
    - `landmark_tolerance`: pixels a matched landmark's centroid may move and still count as
      unmoved (criterion 3).
    - `match_radius`: the largest centroid distance (pixels) at which landmarks of the two
      frames may be paired; `min_area_ratio`: the smallest `min(area) / max(area)` of a pair.
    - `min_landmark_area`: landmark regions smaller than this (pixels) are ignored;
      `max_landmarks`: how many of the largest are compared (1-64).
    - `max_unmatched_landmarks`: landmarks without a partner that criterion 3 tolerates once a
      pair matched (thesis: 0).
    - `min_landmark_contrast` (keyword-only): a region counts as a landmark only if its mean
      grey is at most `(1 - min_landmark_contrast) * A_g`, in [0, 1] (thesis: 0), so regions
      just under the landmark threshold, which flicker with the sensor noise, do not read as
      motion of a stalled rover.
    - `require_landmarks`: a scene with a horizon but no landmark is `"unknown"` rather than
      judged by the horizon alone.
    - `history_len`: frame summaries kept to span `tau` (2-65536).
    - `camera`: a `CameraModel`, to report landmark motion in metres.
    """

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
    ) -> ImmobilityDetector: ...
    def update(
        self,
        timestamp: float,
        signature: GroundSignature,
        horizon_row: int | None,
        regions: Regions | None = None,
    ) -> Verdict:
        """Judges the frame at `timestamp` with its ground `signature`, `horizon_row` (None when
        none) and landmark `regions` (None: no landmarks).
        """
    def reset(self) -> None:
        """Forgets the history (after a reconfiguration): `"unknown"` until a frame `tau` old
        exists again.
        """
    @property
    def tau(self) -> float:
        """`tau`: how far back (seconds) the reference frame is."""
    @property
    def alpha(self) -> float:
        """`alpha`: largest ground-mean change (grey levels) still read as "not moving"."""
    @property
    def stored(self) -> int:
        """Frames stored in the history."""

@final
class FrameReport:
    """What `Pipeline.process` found in one frame.

    Built per call, so it holds plain Rust values; the region table is made at once (it owns
    the regions, its numpy columns are built on first access) and the signature, horizon and
    verdict objects on first access: a report with hundreds of regions is one Rust copy of
    the regions and two Python objects.
    """

    @property
    def timestamp(self) -> float:
        """The frame's timestamp (seconds, the caller's clock)."""
    @property
    def signature(self) -> GroundSignature:
        """The ground signature."""
    @property
    def horizon(self) -> Horizon | None:
        """The horizon, None when only ground is in view."""
    @property
    def landmark_pixels(self) -> int:
        """Landmark pixels below the horizon."""
    @property
    def regions(self) -> Regions:
        """The landmark regions (region `i` has label `i + 1` in `Pipeline.labels()`)."""
    @property
    def verdict(self) -> Verdict:
        """The detector's verdict."""
    def to_dict(self) -> dict[str, Any]:
        """The report as plain numbers (JSON-ready): `timestamp`, `signature`, `horizon`,
        `landmark_pixels`, `region_count`, `regions` (list of dicts), `verdict`.
        """

@final
class Pipeline:
    """The whole per-frame pipeline (ground signature, horizon, landmarks, regions, verdict),
    reusing its buffers from frame to frame. Defaults are the thesis's values, but for the
    detector's `max_unmatched_landmarks` and `min_landmark_contrast` (see `ImmobilityDetector`).

    One pipeline per thread: `process` releases the GIL, and a second thread calling into the
    same pipeline meanwhile gets a `RuntimeError` (already borrowed).

    Every parameter is keyword-only; bad values raise `ConfigError`.

    - `mu1`, `mu2`, `criterion`, `k`: the horizon (thesis Figure 7, as `find_horizon`): the
      lowest row where at least `mu1 * width` pixels meet the criterion (`"darker"`:
      `A_g (1 - mu2) < p < A_g - s_g`; `"differs"`: `p` outside `A_g +- k s_g`), `A_g` and `s_g`
      being the ground window's mean and standard deviation.
    - `ground_rows`: the ground window, the bottom rows (None: the bottom sixth).
    - `landmark_mu2`: the landmark threshold, a landmark pixel being at most `landmark_mu2 * A_g`
      (None: `mu2`).
    - `beta`: unused by the landmark labelling, accepted for symmetry with `grow_regions`;
      `min_area`: the smallest landmark region (pixels).
    - `tau`, `alpha`, `horizon_tolerance`, `landmark_tolerance`, `match_radius`,
      `min_area_ratio`, `min_landmark_area`, `max_landmarks`, `max_unmatched_landmarks`,
      `min_landmark_contrast`, `require_landmarks`, `history_len`, `camera`: the detector's, as
      `ImmobilityDetector` (`help(wheelleg.ImmobilityDetector)` explains each).
    - `want_labels` / `want_display`: keep each frame's label image / Figure 8d display
      (`labels()`, `labels_view()`, `landmark_display()`).
    - `denoise`: None or `"off"` (the thesis: no filter), or a filter (`"box3"`, `"gauss3"`,
      `"median3"`, `"gauss5"`, as `denoise()`) run on the frames whose raw ground window is
      noisy: its standard deviation `s_g` at least `denoise_min_std` times `A_g`, and then the
      sensor noise (`noise_sigma` of the ground window) at least `denoise_min_noise` times
      `A_g`. The filtered frame then gives every result (signature, horizon, landmarks,
      regions, images). The defaults (0.14, 0.08) are the rule measured on the twin (a 3x3 box
      on its 5 % light, never on 50 % and 100 %); both 0 filter every frame.
    - `denoise_temporal`: average the filtered frames over this many frames (an exponential
      moving average; a power of two up to 64; 1, the default: none), which a stalled rover's
      static view allows; `denoise_require_landmarks`: on filtered frames a verdict needs
      landmarks (a horizon alone gives `"unknown"`: in dim light it is where the rover's own
      light fades). `denoise="box3", denoise_temporal=8, denoise_require_landmarks=True` is
      terrain-core's `DenoiseParams::low_light()`, measured on the twin's 5 % light.
    """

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
        denoise_temporal: int = 1,
        denoise_require_landmarks: bool = False,
    ) -> Pipeline: ...
    def process(self, frame: _Frame, timestamp: float) -> FrameReport:
        """Processes `frame` (2-D `uint8`, read in place) taken at `timestamp` (seconds, finite and
        non-decreasing) and returns its report. On an error the frame is dropped and the
        detector is unchanged.
        """
    def reset_detector(self) -> None:
        """Forgets the detector's history (after a reconfiguration)."""
    def landmark_mask(self, out: _Frame | None = None) -> _Frame | None:
        """The last frame's landmark mask (255 / 0), or None before the first frame (or after a
        frame that failed). A new array, or with `out` (a writeable C-contiguous `uint8` array
        of the frame's shape) copied into `out`, which is returned: no allocation per frame.
        Either way the array is the caller's: the next frame never changes it.
        """
    def landmark_display(self, out: _Frame | None = None) -> _Frame | None:
        """The last frame's landmark display (Figure 8d), or None unless the pipeline was made
        with `want_display=True` and a frame was processed. A new array, or copied into `out`
        as for `landmark_mask`.
        """
    def labels(self, out: _Labels | None = None) -> _Labels | None:
        """The last frame's `uint32` label image (region `i` has label `i + 1`), or None unless the
        pipeline was made with `want_labels=True` and a frame was processed. A new array, or
        with `out` (a writeable C-contiguous `uint32` array of the frame's shape) copied into
        `out`, which is returned: reusing one `out` from frame to frame allocates nothing (a
        fresh 4-bytes-a-pixel array per frame can page-fault on every frame at 1080p). Either
        way the array is the caller's: the next frame never changes it. When None is returned
        `out` is left as it was (but an `out` that is not a 2-D `uint32` array still raises).
        """
    def labels_view(self) -> _Labels | None:
        """The last frame's `uint32` label image as a read-only array, without a copy, or None
        (as for `labels`). The array's memory belongs to that frame: the next `process` never
        changes it, and it outlives the pipeline (slices of it keep it alive too; `copy()` it
        to write). The first call after a frame takes the pipeline's own label buffer, and the
        next frame is painted into another one; later calls for the frame share it. Once every
        view of a buffer is gone the buffer is reused for a later frame, so a loop that keeps
        only the last frame's views allocates nothing.
        """
    @property
    def denoise(self) -> str:
        """The filter named by `denoise` (`"off"` when the pipeline never denoises)."""
    @property
    def denoise_temporal(self) -> int:
        """`denoise_temporal`: the frames the filtered frames are averaged over (1: none)."""
    @property
    def denoise_require_landmarks(self) -> bool:
        """`denoise_require_landmarks`: whether a verdict on a filtered frame needs landmarks."""
    def last_report(self) -> FrameReport | None:
        """The report of the last frame processed without error, or None."""

@final
class SyntheticScene:
    """A seeded synthetic terrain scene: a backdrop, textured ground and rocks, rendered as the
    rover would see it after driving `offset` metres forward.
    """

    def render(self, offset: float = 0.0, frame_seed: int = 0) -> _Frame:
        """The view after `offset` metres of forward travel, with sensor noise seeded by
        `frame_seed`: a new `(height, width)` `uint8` array.
        """
    @property
    def width(self) -> int:
        """Image width in pixels."""
    @property
    def height(self) -> int:
        """Image height in pixels."""
    @property
    def horizon_row(self) -> int | None:
        """The backdrop's last row (None: ground only)."""
    @property
    def rocks(self) -> int:
        """Number of rocks in the scene."""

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
    """A seeded synthetic scene of `width` x `height` pixels (terrain-core's `synth`). Unset
    options keep the generator's defaults; `featureless` true gives ground only, no backdrop
    and no rocks (the thesis's "no surroundings" case); `backdrop` false removes the backdrop.

    - `seed`: the rock layout and the ground texture.
    - `horizon_row`: the skyline, rows `0..=horizon_row` being backdrop (above the centre row).
    - `ground_level`, `sky_level`, `rock_level`: the grey levels of the ground (its mean), the
      backdrop and the rocks; `ground_noise`: the amplitude of the ground texture, uniform in
      `ground_level +- ground_noise`.
    - `rocks`: how many rocks lie in the strip 0.3-6.3 m ahead of the start (at most 10 000).
    - `sensor_noise`: the standard deviation of the per-frame sensor noise (grey levels), added
      after the lighting `gain` (1: the scene as specified).
    """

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

    def group_move(self, targets: _Targets, duration_s: float = 0.0) -> None:
        """Moves all `targets` (`{channel: pulse_us}` or `[(channel, pulse_us), ...]`)
        together, arriving after `duration_s` seconds (0: as fast as possible). One
        target outside its limits: nothing is sent, `ConfigError` names the channel.
        """
    def is_moving(self) -> bool:
        """Whether any servo is still moving."""
    def positions(self, channels: Iterable[int]) -> list[int]:
        """Current pulse widths (us) of `channels`."""
    def relax(self, channels: Iterable[int]) -> None:
        """Turns the pulses of `channels` off (the servos go limp)."""
    def send_home_pose(self) -> None:
        """Sends the home pose now (untimed)."""
    @property
    def limits(self) -> dict[int, tuple[int, int]]:
        """The limits enforced, `{channel: (min_us, max_us)}`."""
    def __exit__(
        self,
        _exc_type: type[BaseException] | None = None,
        _exc: BaseException | None = None,
        _tb: TracebackType | None = None,
    ) -> bool:
        """Closes the port, leaving the servos where they are."""

class _MotorController(_Device):
    """The methods ``RoboClaw`` and ``Sabertooth`` share (stub only)."""

    def set_duty(self, left: float, right: float) -> None:
        """Sets the signed duty of each side, `left` and `right`, in [-1, 1] (anything else,
        or NaN, is refused).
        """
    def set_speed(self, left: int, right: int) -> None:
        """Sets the signed speed of each side, `left` and `right`, in encoder counts per
        second.
        """
    def stop(self) -> None:
        """Stops both motors."""
    def encoders(self) -> tuple[int, int]:
        """Encoder counts `(left, right)`."""
    def speeds(self) -> tuple[int, int]:
        """Measured speeds `(left, right)` in counts per second."""
    def battery_volts(self) -> float:
        """Main battery voltage in volts."""
    def __exit__(
        self,
        exc_type: type[BaseException] | None = None,
        _exc: BaseException | None = None,
        _tb: TracebackType | None = None,
    ) -> bool:
        """Stops the motors and closes the port. A failing stop is raised unless an
        exception is already propagating.
        """

@final
class Ssc32(_ServoController):
    """A Lynxmotion SSC-32 servo controller on a serial port.

    Opens the SSC-32 at `port` (e.g. `"/dev/ttyUSB0"`) at `baud` (its jumpers: 2400, 9600,
    38400 or 115200). `limits`: `{channel: (min_us, max_us)}` (None: 500-2500 us on all 32
    channels; a channel missing from a dict is disabled). `home`: the known pose,
    `{channel: pulse_us}`. Raises `DeviceError` if the port cannot be opened.

    Every target is checked against `limits` before anything is sent. The board ignores the
    move time on a channel's first command, so a timed move to a channel with no known
    position is preceded by the `home` pose (untimed), or refused when `home` does not cover
    it: send a first untimed move (`duration_s=0`) or give `home`. The board reports
    `positions` in steps of 10 us.
    """

    def __new__(
        cls,
        port: str,
        baud: int = 9600,
        limits: _Limits | None = None,
        *,
        home: _Targets | None = None,
    ) -> Ssc32: ...
    def version(self) -> str:
        """The board's firmware version text."""

@final
class Maestro(_ServoController):
    """A Pololu Maestro servo controller on a serial port (its USB command port or TTL serial).

    Opens the Maestro at `port` at `baud`. `protocol`: `"compact"` (default) or `"pololu"`
    (addressed to `device`, its device number, 0-127: needed when several devices share a
    line); `crc`: as set in the device's serial settings. `limits`:
    `{channel: (min_us, max_us)}` (None: 500-2500 us on all 24 channels; a channel missing
    from a dict is disabled); `home`: the known pose, `{channel: pulse_us}`;
    `multiple_targets`: send a group move as one "set multiple targets" command (False: one
    "set target" per channel, for the Micro Maestro 6, which lacks it). Raises
    `DeviceError` if the port cannot be opened.

    A group move over a duration gives every channel the speed that makes them all arrive
    together.
    """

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
    ) -> Maestro: ...
    def errors(self) -> int:
        """The device's error register (0: no error), read and cleared."""

@final
class RoboClaw(_MotorController):
    """A Basicmicro RoboClaw motor controller (packet serial) on a serial port. Writes are
    acknowledged, reads CRC-checked; the device's own serial timeout (`timeout_s`) stops the
    motors if the host goes quiet.

    Opens the RoboClaw at `port` at `baud` (as set on the board), packet serial `address`
    0x80-0x87, and arms its serial timeout of `timeout_s` seconds (0 disables it: not
    recommended). Raises `DeviceError` if the port cannot be opened or the board does not
    answer.
    """

    def __new__(
        cls, port: str, baud: int = 38400, address: int = 0x80, timeout_s: float = 1.0
    ) -> RoboClaw: ...
    def firmware_version(self) -> str:
        """The firmware version text."""

@final
class Sabertooth(_MotorController):
    """A Dimension Engineering Sabertooth motor driver (packetized serial) on a serial port.
    Receive-only: `set_speed`, `encoders`, `speeds` and `battery_volts` raise `DeviceError`.

    Opens the Sabertooth at `port` at `baud` (2400, 9600, 19200 or 38400), packetized
    serial `address` 128-135 (its DIP switches), sends the autobaud byte and arms its serial
    timeout of `timeout_s` seconds (0 disables it). Raises `DeviceError` if the port cannot
    be opened.
    """

    def __new__(
        cls, port: str, baud: int = 9600, address: int = 128, timeout_s: float = 1.0
    ) -> Sabertooth: ...

# ---------------------------------------------------------------------------------- control

@final
class Gait:
    """A gait: an initial pose and the poses of the leg cycle (deploy, steps, retract), each a
    group move of servo values held for a duration.
    """

    @staticmethod
    def builtin(name: str) -> Gait:
        """
        The built-in gait `name`: `"six-leg"` (the thesis's Appendix A), `"four-leg"`, `"ripple"`.
        """
    @staticmethod
    def builtin_names() -> list[str]:
        """The names of the built-in gaits."""
    @staticmethod
    def from_toml(text: str) -> Gait:
        """A gait from `text`, the text of a gait TOML file."""
    @property
    def name(self) -> str:
        """The gait's name."""
    @property
    def legs(self) -> int:
        """How many legs it walks on."""
    @property
    def units(self) -> str:
        """The unit of its servo values: `"qwerk"` (0-255, mapped onto each channel's limits) or
        `"us"` (pulse widths).
        """
    @property
    def poses(self) -> list[_PoseTuple]:
        """The leg-cycle poses, in order: `(name, {channel: value}, duration_s)`."""
    @property
    def phases(self) -> list[str]:
        """The phase of each pose in `poses`: `"deploy"`, `"step"` or `"retract"`."""
    @property
    def initial_pose(self) -> _PoseTuple:
        """The initial pose, sent after connecting: `(name, {channel: value}, duration_s)`."""
    def validate(self, limits: _Limits | None = None) -> None:
        """Checks every pose against `limits` (`{channel: (min_us, max_us)}`; None: 500-2500 us
        on channels 0-31); `ConfigError` names the gait, the pose and the channel.
        """
    def targets(self, pose: int, limits: _Limits | None = None) -> list[tuple[int, int]]:
        """The servo targets `[(channel, pulse_us), ...]` of pose `pose` under `limits`."""
    def initial_targets(self, limits: _Limits | None = None) -> list[tuple[int, int]]:
        """The servo targets of the initial pose under `limits`."""

@final
class RoverConfig:
    """A whole rover configuration from its TOML text: servo and motor controllers (ports, baud
    rates, limits), gait, camera mount, detector and controller parameters.
    """

    @staticmethod
    def from_toml(text: str) -> RoverConfig:
        """Parses and validates `text`; `ConfigError` names the offending field."""
    @property
    def servo(self) -> dict[str, Any]:
        """`[servo]`: `kind` (`"ssc32"` / `"maestro"`), `port`, `baud`, `device` (Maestro Pololu
        device number or None), `limits` `{channel: (min_us, max_us)}`, `home`
        `{channel: pulse_us}` or None.
        """
    @property
    def limits(self) -> dict[int, tuple[int, int]]:
        """The servo limits, `{channel: (min_us, max_us)}`."""
    @property
    def motor(self) -> dict[str, Any]:
        """`[motor]`: `kind` (`"roboclaw"` / `"sabertooth"`), `port`, `baud`, `address`,
        `serial_timeout_s`.
        """
    @property
    def gait(self) -> str:
        """The gait as written: a built-in name or a file path (see `gait_is_file`)."""
    @property
    def gait_is_file(self) -> bool:
        """Whether `gait` names a file (to read and pass to `load_gait`)."""
    @property
    def camera(self) -> dict[str, Any]:
        """`[camera]`: `source` (str or None), `height_m`, `tilt_deg`, `hfov_deg`, `width`,
        `height`.
        """
    @property
    def detector(self) -> dict[str, float]:
        """`[detector]`: `tau_s`, `alpha`."""
    @property
    def controller(self) -> dict[str, Any]:
        """`[controller]` (with `drive_speed` from `[drive]`): `drive_speed`, `stop_settle_s`,
        `settle_s`, `max_deployments`, `leg_cycles_per_deployment`, `drive_refresh_s`,
        `confirm_stuck_s`, `escalation_cycles`, `restall_window_s`, `restall_confirm_s`,
        `mobility_confirm_s`.
        """
    def camera_model(self) -> CameraModel:
        """The camera model of the mount."""
    def load_gait(self, file_contents: str | None = None) -> Gait:
        """The gait, validated against the servo limits: the built-in one, or the one parsed from
        `file_contents` (the text of the file `gait` names).
        """
    def home_targets(self, gait: Gait) -> list[tuple[int, int]]:
        """The pose to send after connecting, `[(channel, pulse_us), ...]`: `[servo.home]` if
        given, else the initial pose of `gait`.
        """
    def controller_for(self, gait: Gait) -> ReconfigController:
        """A `ReconfigController` for `gait` with this configuration's controller parameters."""

@final
class Action:
    """What the controller asks the rover to do: `kind` is `"drive"` (with `speed`),
    `"stop_wheels"`, `"deploy_legs"` / `"gait_step"` / `"retract_legs"` (with `pose`, an index
    into `Gait.poses`, and `duration_s`), `"reset_detector"` or `"give_up"` (with
    `deployments`).
    """

    @property
    def kind(self) -> str:
        """The action's kind."""
    @property
    def speed(self) -> float | None:
        """Wheel duty in [-1, 1] for `"drive"`, else None."""
    @property
    def pose(self) -> int | None:
        """The pose index for the leg actions, else None."""
    @property
    def duration_s(self) -> float | None:
        """The group-move duration in seconds for the leg actions, else None."""
    @property
    def deployments(self) -> int | None:
        """Consecutive failed deployments for `"give_up"`, else None."""
    @property
    def is_leg_action(self) -> bool:
        """Whether this moves the legs."""
    def to_dict(self) -> dict[str, Any]:
        """`{kind, speed, pose, duration_s, deployments}` (JSON-ready)."""
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...

@final
class ReconfigController:
    """The reconfiguration controller (thesis Figure 6): verdicts and the time in, wheel and leg
    actions out. Sans-io: it reads no clock and touches no device; times are the caller's
    seconds. Call `start(now)` first, then `on_verdict` for each verdict and `tick` regularly.

    A controller walking with `gait` (a `Gait`); the defaults are rover-hal's. Bad values raise
    `ConfigError`.

    - `max_deployments`: consecutive deployments without regained mobility before giving up;
      `drive_speed`: the wheel duty in [-1, 1] while driving.
    - `stop_settle_s`: seconds between stopping the wheels and the first leg pose; `settle_s`:
      seconds after starting and after a leg cycle during which verdicts are ignored.
    - `leg_cycles_per_deployment`: leg cycles per deployment (the thesis's Java: 3);
      `escalation_cycles`: a deployment after failed ones plays up to this many more leg
      cycles, one more per failure.
    - `drive_refresh_s`: repeat the drive action this often, for the motors' watchdog.
    - `confirm_stuck_s`: the legs deploy once Stuck verdicts have held this long (0: at the
      first, as the thesis).
    - `restall_window_s`: Stuck again this soon after the legs retracted (no Moving verdict
      since) is a re-stall, which confirms after `restall_confirm_s` (`restall_window_s = 0`
      turns the rule off).
    - `mobility_confirm_s`: after a deployment, Moving verdicts must hold this long, with no
      Stuck or Unknown verdict between them, for mobility to count as regained (the failure
      count reset, the re-stall rule off); 0 lets the first Moving verdict count.
    """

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
    ) -> ReconfigController: ...
    def start(self, now: float) -> list[Action]:
        """Starts driving at `now`."""
    def halt(self, now: float) -> list[Action]:
        """Stops everything at `now` (wheels stopped, legs left where they are)."""
    def on_verdict(self, verdict: Verdict) -> list[Action]:
        """Feeds `verdict`, the detector's; returns the actions to carry out, in order."""
    def tick(self, now: float) -> list[Action]:
        """Advances the time to `now`; returns the actions due (the next pose, driving again)."""
    def on_gait_progress(self, now: float, pose_done: int) -> list[Action]:
        """Reports that pose `pose_done` has finished at `now` (earlier than its duration, e.g.
        from the servo controller's `is_moving()`).
        """
    @property
    def mode(self) -> str:
        """The mode: `"idle"`, `"driving"`, `"stopping_wheels"`, `"deploying"`, `"stepping"`,
        `"retracting"`, `"gave_up"` or `"halted"`.
        """
    @property
    def transitions(self) -> list[dict[str, Any]]:
        """Every mode change so far: dicts `{time, from, to, cause}` (cause in words)."""
    @property
    def failed_deployments(self) -> int:
        """Consecutive deployments without regained mobility."""
    @property
    def total_deployments(self) -> int:
        """Deployments since the start."""
    @property
    def current_pose(self) -> int | None:
        """The gait pose being played, or None."""
    @property
    def params(self) -> dict[str, Any]:
        """The controller's parameters, a dict."""

# ------------------------------------------------------------------------------ digital twin

@final
class SimConfig:
    """Everything a closed-loop run of the twin needs: the course, the gait, the light, the camera
    and the time limit. The defaults are the demo's: solid ground then a sand dune, the four-leg
    gait, 100 % light, a 200x150 camera at 10 fps, at most 240 simulated seconds. Checked when
    made: a bad value raises `ConfigError` saying which and why.

    - `course`: a built-in course's name (`SimConfig.builtin_courses()`); `course_toml`: the
      text of a course TOML file instead.
    - `gait`: a built-in gait's name or a `Gait` (None: four-leg); `lighting`: 5, 50 or 100
      (percent) or `"glowstick"`, `"lamp"`, `"fluorescent"` (None: 100); `featureless`: ground
      without texture, rocks or backdrop (the thesis's Antarctica case); `seed`: the rocks and
      the sensor noise.
    - `width`, `height`, `fps`: the camera's frame size (pixels) and rate; `duration_s`: the
      longest run (simulated seconds); `stop_past_barriers_m`: end once this far past the last
      dune or obstacle (default 0.3; None: run to the time limit); `physics_dt`: the physics
      step (seconds).
    - `confirm_stuck_s`: how long Stuck verdicts must hold before the legs deploy (None:
      rover-sim's default; 0 is the thesis).
    - `keep_frames`: how many frame records the run keeps in memory (None: all of them, for the
      plots; 0: none, e.g. when streaming), and with a bound, `keep_changes`: how many frames at
      which something changed, events and truly stuck intervals it keeps.
    - `frame_loss`: the fraction of camera frames the camera loses, in [0, 1) (counted as
      dropped).
    """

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
    ) -> SimConfig: ...
    @staticmethod
    def builtin_courses() -> list[str]:
        """The names of the built-in courses (the thesis's three set-ups)."""
    @property
    def course(self) -> str:
        """The course's name."""
    @property
    def course_description(self) -> str:
        """The course's description."""
    @property
    def start_x(self) -> float:
        """Where the rover starts (m)."""
    @property
    def end_x(self) -> float:
        """Where the course ends (m)."""
    @property
    def zones(self) -> list[dict[str, Any]]:
        """The course's zones, in order: dicts `{kind, start, end, stalls_wheels}` (metres;
        `kind` one of `"tile"`, `"solid"`, `"loose_sand"`, `"dune"`, `"obstacle"`).
        """
    @property
    def gait(self) -> str:
        """The gait's name."""
    @property
    def lighting_percent(self) -> int:
        """The light, percent of the thesis's brightest (5, 50 or 100)."""
    @property
    def featureless(self) -> bool:
        """Whether the terrain is featureless."""
    @property
    def seed(self) -> int:
        """The seed."""
    @property
    def width(self) -> int:
        """Camera frame width (pixels)."""
    @property
    def height(self) -> int:
        """Camera frame height (pixels)."""
    @property
    def fps(self) -> float:
        """Camera frames per second."""
    @property
    def duration_s(self) -> float:
        """The longest run (simulated seconds)."""
    @property
    def stop_past_barriers_m(self) -> float | None:
        """End once this far (m) past the last dune or obstacle, or None."""
    @property
    def physics_dt(self) -> float:
        """The physics step (s)."""
    @property
    def confirm_stuck_s(self) -> float:
        """Seconds Stuck verdicts must hold before the legs deploy."""
    @property
    def keep_frames(self) -> int | None:
        """Frame records the run keeps in memory: None for all of them, 0 for none."""
    @property
    def keep_changes(self) -> int | None:
        """With a bound on the frames kept: how many changed frames, events and truly stuck
        intervals are kept (None when everything is kept).
        """
    @property
    def frame_loss(self) -> float:
        """The fraction of camera frames the camera loses."""
    @property
    def tau(self) -> float:
        """The detector's `tau` (s): how far back the reference frame is."""

@final
class SimFrame:
    """One camera frame of a closed-loop run: its time, the controller's mode, the detector's
    verdict, the ground truth, the deployments so far and the actions carried out since the
    previous frame; from `ClosedLoop.step` also what the pipeline found (horizon, regions) and,
    when asked, the camera frame itself.
    """

    @property
    def time(self) -> float:
        """Simulated time of the frame (s)."""
    @property
    def mode(self) -> str:
        """The controller's mode after it judged the frame (as `ReconfigController.mode`)."""
    @property
    def verdict(self) -> Verdict:
        """The detector's verdict on the frame, with its evidence."""
    @property
    def verdict_summary(self) -> str:
        """The verdict in a few words, e.g. `Moving (ground +3.1)` or `Stuck (3/3 landmarks)`."""
    @property
    def x(self) -> float:
        """True forward position (m)."""
    @property
    def speed(self) -> float:
        """True speed over the ground (m/s)."""
    @property
    def truly_stuck(self) -> bool:
        """Whether the rover is truly stuck (commanded to move on its wheels but not moving)."""
    @property
    def legs_deployed(self) -> bool:
        """Whether the legs are deployed."""
    @property
    def deployments(self) -> int:
        """Leg deployments so far."""
    @property
    def truth(self) -> dict[str, Any]:
        """All of the ground truth: a dict `{time, x, y, heading, speed, commanded_speed,
        wheel_speed, sinkage, zone, legs_deployed, truly_stuck}`.
        """
    @property
    def actions(self) -> list[dict[str, Any]]:
        """The actions carried out since the previous frame: dicts `{time, kind, speed, pose,
        duration_s, deployments}`.
        """
    @property
    def signature(self) -> GroundSignature | None:
        """The ground signature of the frame (None for the frames of a `SimResult`)."""
    @property
    def horizon(self) -> Horizon | None:
        """The horizon found in the frame (None when none was found, and for the frames of a
        `SimResult`).
        """
    @property
    def regions(self) -> Regions | None:
        """The landmark regions of the frame (None for the frames of a `SimResult`)."""
    @property
    def frame(self) -> _Frame | None:
        """The grey camera frame, read-only `(height, width)` `uint8`, when the step was asked for
        it (`ClosedLoop.step(with_frame=True)`), else None.
        """
    def to_dict(self) -> dict[str, Any]:
        """`{time, mode, verdict, verdict_summary, x, speed, truly_stuck, legs_deployed,
        deployments}` (JSON-ready).
        """

@final
class Detection:
    """The camera frame of the first Stuck verdict and what the pipeline found in it: enough for
    the four-panel figure.
    """

    @property
    def time(self) -> float:
        """Simulated time of the frame (s)."""
    @property
    def x(self) -> float:
        """True position at that time (m)."""
    @property
    def truth(self) -> dict[str, Any]:
        """All of the ground truth at that time (the keys of `SimFrame.truth`)."""
    @property
    def frame(self) -> _Frame:
        """The grey camera frame, read-only `(height, width)` `uint8`."""
    @property
    def landmark_mask(self) -> _Frame:
        """The landmark mask (255 landmark, 0 not), read-only `(height, width)` `uint8`."""
    @property
    def signature(self) -> GroundSignature:
        """The ground signature."""
    @property
    def horizon(self) -> Horizon | None:
        """The horizon, or None."""
    @property
    def regions(self) -> Regions:
        """The landmark regions."""
    @property
    def verdict(self) -> Verdict:
        """The verdict (Stuck) and its evidence."""

@final
class SimResult:
    """What a finished run gives back: the timeline (one record per camera frame), the events,
    the truly stuck intervals, the metrics and the detection snapshot.
    """

    @property
    def course(self) -> str:
        """The course's name."""
    @property
    def gait(self) -> str:
        """The gait's name."""
    @property
    def seed(self) -> int:
        """The seed."""
    @property
    def end_reason(self) -> str:
        """Why the run ended: `"time limit"`, `"gave up"`, `"past the last barrier"` or `"end of
        the course"`.
        """
    @property
    def wall_time_s(self) -> float:
        """Real time the run took (s): pseudo-terminal round trips, rendering, vision."""
    @property
    def metrics(self) -> dict[str, Any]:
        """The results, a dict: `start_x_m`, `end_x_m`, `time_s`, `wheels_stopped`,
        `legs_deployed`, `deployments`, `continued_progress`, `gave_up` (the thesis's columns),
        `frames`, `stuck_intervals`, `truly_stuck_s`, `detection_latency_mean_s` and
        `detection_latency_max_s` (None when nothing was detected), `false_stuck_verdicts`,
        `false_deployments`, `missed_stuck`, `unknown_verdicts`, `wheel_odometry_m`.
        """
    @property
    def counters(self) -> dict[str, Any]:
        """What the run counted, whatever it kept: a dict `frames` (delivered by the camera),
        `frames_judged`, `frames_dropped` (lost by the camera, not judged), `frames_overrun`
        (more real time than the frame period), `verdicts` (`moving`, `stuck`, `unknown`),
        `actions` by kind (`drive`, `stop_wheels`, `deploy_legs`, `gait_step`,
        `retract_legs`, `reset_detector`, `give_up`), `transitions`, `events`, `deployments`,
        `stuck_intervals`.
        """
    def summary(self) -> str:
        """The metrics in words (a few lines)."""
    @property
    def timeline(self) -> dict[str, Any]:
        """The timeline as columns, one entry per camera frame: numpy arrays `time`, `x`, `y`,
        `speed`, `commanded_speed`, `sinkage` (`float64`), `truly_stuck`, `legs_deployed`
        (`bool`), `deployments` (`uint32`), and lists of str `mode` and `verdict`.
        """
    @property
    def frames(self) -> list[SimFrame]:
        """Every camera frame, as `SimFrame`s (without images)."""
    def changes(self) -> list[SimFrame]:
        """The frames at which the mode, the verdict's kind or the number of deployments changed
        (the first frame included): the short timeline to print.
        """
    @property
    def events(self) -> list[dict[str, Any]]:
        """The events in time order (see `SimResult` for their keys): dicts with `time`, `kind`
        (`"transition"`, `"first_truly_stuck"`, `"first_stuck_verdict"`, `"detector_reset"`,
        `"gave_up"`, `"ended"`) and `text`, plus `from`/`to`/`cause`, `x`, `deployments` or
        `reason`.
        """
    @property
    def stuck_intervals(self) -> list[dict[str, Any]]:
        """The intervals in which the rover was truly stuck: dicts `{start, end, detected_at,
        latency}` (seconds; `end` None if the run ended in it, `detected_at` and `latency` None
        when the detector never said Stuck within it).
        """
    @property
    def detection(self) -> Detection | None:
        """The frame of the first Stuck verdict and what the pipeline found in it, or None."""
    def __len__(self) -> int: ...

@final
class ClosedLoop:
    """The closed loop of the twin: camera, vision, verdict, reconfiguration, the real rover-hal
    drivers over pseudo-terminals to the device emulators, physics, and back to the camera, on
    simulated time. `step()` advances one camera frame; `run()` goes to the end; `finish()`
    ends it and gives the `SimResult`. A context manager: leaving it closes the emulators.

    Built and started from `config` (default: `SimConfig()`, the demo): emulators on
    pseudo-terminals, the drivers opened on them, the twin, the pipeline and the controller; the
    first frame is judged. With `stream` (a path), every frame record, dropped frame, event and
    truly stuck interval is written to that file as JSON Lines as the run goes, and the counters
    and metrics at the end (rover-sim's `stream` module describes the lines). Raises
    `DeviceError` if a device cannot be opened, `OSError` if the file cannot be created.

    Not shareable between threads while in use: give each thread its own.
    """

    def __new__(
        cls, config: SimConfig | None = None, *, stream: str | os.PathLike[str] | None = None
    ) -> ClosedLoop: ...
    def step(self, with_frame: bool = False) -> SimFrame | None:
        """Advances to the next camera frame and judges it; returns its `SimFrame` (with the grey
        frame when `with_frame`), or None once the run has ended.
        """
    def latest(self, with_frame: bool = False) -> SimFrame | None:
        """The latest judged frame (the first one, at time 0, right after the loop is made) as a
        `SimFrame`, with the grey frame when `with_frame`; None before any frame.
        """
    def run(self) -> SimResult:
        """Runs to the end and returns the result (the loop is finished afterwards)."""
    def finish(self) -> SimResult:
        """Ends the run now (if it has not ended) and returns the result; the loop is finished
        afterwards.
        """
    def close(self) -> None:
        """Stops the drivers and closes the emulators without a result (idempotent)."""
    def frame(self) -> _Frame:
        """The camera's current frame: a new `(height, width)` `uint8` array (a copy: the twin
        renders the next frame into its own buffer).
        """
    @property
    def now(self) -> float:
        """Simulated time (s)."""
    @property
    def mode(self) -> str:
        """The controller's mode."""
    @property
    def end_reason(self) -> str | None:
        """Why the run ended, once it has (see `SimResult.end_reason`), else None."""
    @property
    def truth(self) -> dict[str, Any]:
        """Ground truth after the latest physics step (the keys of `SimFrame.truth`)."""
    @property
    def frames(self) -> int:
        """Camera frames judged so far."""
    @property
    def counters(self) -> dict[str, Any]:
        """What the loop has counted so far (the keys of `SimResult.counters`)."""
    @property
    def wall_time_s(self) -> float:
        """Real time spent so far (s)."""
    @property
    def is_open(self) -> bool:
        """Whether the loop is still open (neither finished nor closed)."""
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
    """Runs the closed loop of `config` (default: `SimConfig()`, the demo) to the end and returns
    its `SimResult`. `on_frame`, when given, is called with each frame's `SimFrame` (without the
    image; step a `ClosedLoop` yourself for images). The GIL is released while the twin runs.
    """

@final
class ExperimentResult:
    """The rows of a run of the thesis's experiment (Tables 3 and 4): a sequence of dicts, one per
    trial in matrix order (gait, terrain, light, trial), with the CSV's columns
    (`ExperimentResult.columns()`) as keys; `to_csv()`, `to_markdown()` (one table per gait)
    and `summary_markdown()` (one line per cell) format them.
    """

    @staticmethod
    def columns() -> list[str]:
        """The CSV's columns, in order (every row dict has them as keys, and a few more:
        `frames`, `wheel_odometry_m`).
        """
    @property
    def rows(self) -> list[dict[str, Any]]:
        """The rows as a list of dicts."""
    @property
    def retried(self) -> int:
        """How many trials were run again after a device failed (see `run_experiment`)."""
    @property
    def wall_time_s(self) -> float:
        """Real time the experiment took (s)."""
    def to_csv(self) -> str:
        """The rows as CSV, with a header line."""
    def to_markdown(self) -> str:
        """The rows as markdown: one table per gait (the thesis's Table 3 for six legs, Table 4
        for four), its columns and the measured ones.
        """
    def summary_markdown(self) -> str:
        """One markdown line per cell (gait, terrain, light): the trials' means and counts."""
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
    """Runs the thesis's experiment matrix in the twin: every gait x terrain x light x trial
    (trial `i` with seed `first_seed` + `i`), trials on `threads` worker threads, the GIL
    released. `terrains`: built-in course names (default the thesis's three: tile-obstacle,
    sand, solid-then-dune); `lights`: 5, 50, 100 (default all three); `duration_s`: each
    trial's time limit; `retries`: how many times a trial that failed on a device (an emulator
    that missed its real-time deadline on a busy machine) is run again, with the same result
    since simulated time waits for late replies. `trials`: trials per cell; `gaits`: the gaits
    run (built-in names); `width`, `height`, `fps`: the camera. Bad values raise `ConfigError`.
    """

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
