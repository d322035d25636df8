"""Frame sources: cameras, video files, streams, folders of images and ROS images.

Every source is an iterator of :class:`Frame` ``(timestamp, image)`` pairs, where ``image`` is what
the source delivers (an OpenCV BGR ``(H, W, 3)`` array, or a grey ``(H, W)`` array) and
``timestamp`` is in seconds. Turn a frame into the grey ``uint8`` view the pipeline takes with
:func:`gray_of`. OpenCV (``opencv-python-headless``) is imported only when a source needs it; if
wheelleg imports it first, its log is set to errors only (``OPENCV_LOG_LEVEL=ERROR``, unless that
variable is already set), so that a camera that does not open is one error line, not warnings.

Nothing here touches pixels in Python: decoding is OpenCV's, the grey conversion is
``wheelleg.to_gray`` (Rust).

Your own video, camera or folder through the pipeline, one :class:`Frame` after another (here a
folder of three images written first, so that the example runs as it is):

>>> import pathlib, shutil, tempfile, cv2, wheelleg
>>> from wheelleg.sources import gray_of, open_source
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> scene = wheelleg.synth_scene(320, 240, seed=1)
>>> for i in range(3):
...     assert cv2.imwrite(str(folder / f"{i:03}.png"), scene.render(0.0, i))
>>> pipeline = wheelleg.Pipeline()
>>> with open_source(str(folder), fps=10) as frames:  # or "rover.mp4", or "0" for a camera
...     for timestamp, image in frames:
...         small = wheelleg.resize_area(gray_of(image), 200, 150)  # the thesis's size
...         report = pipeline.process(small, timestamp)
>>> report.timestamp, report.verdict.kind  # `tau` (5 s) has not passed yet
(0.2, 'unknown')
>>> shutil.rmtree(folder)
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from wheelleg._native import FrameError, to_gray

__all__ = [
    "IMAGE_SUFFIXES",
    "FolderSource",
    "Frame",
    "FrameSource",
    "VideoSource",
    "from_ros_image",
    "gray_of",
    "open_source",
    "read_image",
    "ros_image_view",
]

#: File name suffixes a :class:`FolderSource` reads (compared case-insensitively).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")


class Frame(NamedTuple):
    """One frame of a source: its ``timestamp`` in seconds and the ``image`` array."""

    timestamp: float
    image: np.ndarray


def _quiet_opencv() -> None:
    """Before OpenCV is imported: its log to errors only, unless ``OPENCV_LOG_LEVEL`` is set."""
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")


def _cv2() -> Any:
    """Import OpenCV (its log quietened by :func:`_quiet_opencv`), or explain how to get it."""
    _quiet_opencv()
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise FrameError(
            "OpenCV is needed for cameras, videos and image files: "
            "pip install 'wheelleg[video]' (opencv-python-headless)"
        ) from exc
    return cv2


def gray_of(image: np.ndarray) -> np.ndarray:
    """The grey ``uint8`` ``(H, W)`` frame of an image as OpenCV gives it.

    A 2-D array is returned as it is (no copy); ``(H, W, 3)`` is taken as BGR and ``(H, W, 4)`` as
    BGRA (OpenCV's orders) and converted by the Rust ``to_gray``; ``(H, W, 1)`` is viewed as 2-D.
    Anything else raises :class:`~wheelleg.FrameError`.
    """
    if not isinstance(image, np.ndarray):
        raise FrameError(f"expected a numpy array, got {type(image).__name__}")
    if image.ndim == 2:
        return image
    if image.ndim == 3:
        channels = image.shape[2]
        if channels == 1:
            return image[:, :, 0]
        if channels == 3:
            return to_gray(image, "bgr")
        if channels == 4:
            return to_gray(image, "bgra")
        raise FrameError(f"expected 1, 3 or 4 channels, got {channels}")
    raise FrameError(f"expected a 2-D or 3-D image array, got {image.ndim} dimensions")


class FrameSource:
    """Base of the frame sources: an iterator of :class:`Frame` and a context manager.

    ``length`` is the number of frames when it is known (files and folders), else ``None``.
    """

    length: int | None = None
    #: The nominal frame rate (frames per second) when it is known, else ``None``.
    fps: float | None = None
    #: A short description of the source for messages.
    name: str = ""

    def __iter__(self) -> Iterator[Frame]:
        raise NotImplementedError

    def close(self) -> None:
        """Release the device or file (idempotent)."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class VideoSource(FrameSource):
    """Frames from OpenCV's ``VideoCapture``: a camera index or device path (``/dev/video0``),
    a video file or a stream URL.

    Timestamps: for a file, the position OpenCV reports (``CAP_PROP_POS_MSEC``), or the frame
    index divided by ``fps`` when that is given or the position is not available; for a camera or
    a stream, the monotonic time since the source was opened (or index / ``fps`` when ``fps`` is
    given). ``width``/``height`` request a capture size from a camera.
    """

    def __init__(
        self,
        source: int | str,
        *,
        fps: float | None = None,
        width: int | None = None,
        height: int | None = None,
    ) -> None:
        if fps is not None and not (fps > 0 and np.isfinite(fps)):
            raise FrameError(f"fps must be a positive number, got {fps}")
        cv2 = _cv2()
        self.name = str(source)
        self._fps = fps
        self._is_file = isinstance(source, str) and os.path.isfile(source)
        if isinstance(source, str) and "://" not in source and not os.path.exists(source):
            raise FrameError(f"no such video file or device: {source}")
        self._cap = cv2.VideoCapture(source)
        if not self._cap.isOpened():
            self._cap.release()
            hint = (
                ": no camera answers at that index (is it plugged in and readable by you?);"
                " a video file or a stream URL works too"
                if isinstance(source, int)
                else ""
            )
            raise FrameError(f"OpenCV could not open {source!r} as a camera, video or stream{hint}")
        if width is not None:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        if height is not None:
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT)) if self._is_file else 0
        self.length = count if count > 0 else None
        rate = float(self._cap.get(cv2.CAP_PROP_FPS))
        self.fps = fps if fps is not None else (rate if rate > 0 and np.isfinite(rate) else None)
        self._closed = False

    def __iter__(self) -> Iterator[Frame]:
        cv2 = _cv2()
        start = time.monotonic()
        index = 0
        last = -1.0
        while not self._closed:
            ok, image = self._cap.read()
            if not ok or image is None:
                return
            if self._fps is not None:
                stamp = index / self._fps
            elif self._is_file:
                stamp = float(self._cap.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0
                if not np.isfinite(stamp) or stamp <= last:
                    # Some back ends report 0 or nothing: fall back to the file's frame rate.
                    rate = float(self._cap.get(cv2.CAP_PROP_FPS))
                    stamp = index / rate if rate > 0 else last + 0.1
            else:
                stamp = time.monotonic() - start
            last = stamp
            index += 1
            yield Frame(stamp, image)

    def close(self) -> None:
        """Release the capture."""
        if not self._closed:
            self._closed = True
            self._cap.release()


class FolderSource(FrameSource):
    """The image files of a folder in sorted name order, at ``fps`` frames a second.

    Timestamps are ``index / fps``. Files that OpenCV cannot decode raise
    :class:`~wheelleg.FrameError` naming the file.
    """

    def __init__(self, folder: str | os.PathLike[str], *, fps: float = 10.0) -> None:
        if not (fps > 0 and np.isfinite(fps)):
            raise FrameError(f"fps must be a positive number, got {fps}")
        path = Path(folder)
        if not path.is_dir():
            raise FrameError(f"not a folder: {path}")
        self.name = str(path)
        self._fps = fps
        self.fps = fps
        self.files = sorted(
            p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES
        )
        if not self.files:
            raise FrameError(f"no image files in {path} (looked for {', '.join(IMAGE_SUFFIXES)})")
        self.length = len(self.files)

    def __iter__(self) -> Iterator[Frame]:
        for index, file in enumerate(self.files):
            yield Frame(index / self._fps, read_image(file))


def read_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read one image file with OpenCV (BGR, or grey for grey files); ``FrameError`` if it fails."""
    cv2 = _cv2()
    file = Path(path)
    if not file.is_file():
        raise FrameError(f"no such image file: {file}")
    image = cv2.imread(str(file), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise FrameError(f"OpenCV could not decode {file} as an image")
    if image.dtype != np.uint8:
        raise FrameError(f"{file}: only 8-bit images are supported, got {image.dtype}")
    return image


def open_source(spec: str | int, *, fps: float | None = None) -> FrameSource:
    """Open a source from a command-line style description.

    A whole number (``"0"``) is a camera index, a folder is a :class:`FolderSource` (at ``fps``,
    default 10), anything else a video file or stream URL for :class:`VideoSource`.
    """
    if isinstance(spec, int) or (isinstance(spec, str) and spec.isdigit()):
        return VideoSource(int(spec), fps=fps)
    if os.path.isdir(spec):
        return FolderSource(spec, fps=10.0 if fps is None else fps)
    return VideoSource(spec, fps=fps)


# --- ROS sensor_msgs/Image ---------------------------------------------------------------------

#: encoding -> (bytes per pixel, channels, wheelleg.to_gray format or None for grey)
_ROS_ENCODINGS: dict[str, tuple[int, int, str | None]] = {
    "mono8": (1, 1, None),
    "8uc1": (1, 1, None),
    "rgb8": (3, 3, "rgb"),
    "bgr8": (3, 3, "bgr"),
    "rgba8": (4, 4, "rgba"),
    "bgra8": (4, 4, "bgra"),
    "yuv422_yuy2": (2, 2, "yuyv"),
    "yuyv": (2, 2, "yuyv"),
}


def _ros_buffer(data: Any) -> np.ndarray:
    """A flat ``uint8`` array over the message's data, without a copy when it is a buffer."""
    if isinstance(data, np.ndarray):
        if data.dtype != np.uint8:
            raise FrameError(f"image data must be uint8, got {data.dtype}")
        return data.reshape(-1)
    try:
        view = memoryview(data)
    except TypeError:
        if isinstance(data, Sequence):
            try:
                return np.asarray(data, dtype=np.uint8)  # a list of ints: one copy is unavoidable
            except (OverflowError, ValueError, TypeError) as exc:
                raise FrameError(f"image data is not a sequence of bytes: {exc}") from exc
        raise FrameError(
            f"image data must be bytes-like or a sequence of ints, got {type(data).__name__}"
        ) from None
    if view.itemsize != 1:
        raise FrameError(f"image data must be bytes, got items of {view.itemsize} bytes")
    return np.frombuffer(view.cast("B") if view.format != "B" else view, dtype=np.uint8)


def _field(msg: Any, name: str) -> Any:
    try:
        return getattr(msg, name)
    except AttributeError:
        raise FrameError(f"not a sensor_msgs/Image: it has no '{name}' field") from None


def ros_image_view(msg: Any) -> tuple[np.ndarray, str | None]:
    """A zero-copy view of a ``sensor_msgs/Image``-shaped message and its pixel format.

    Returns ``(array, format)``: ``(H, W)`` for ``mono8`` (format ``None``), ``(H, W, C)`` for
    ``rgb8``/``bgr8``/``rgba8``/``bgra8`` and ``(H, 2W)`` for ``yuv422_yuy2``/``yuyv`` (format
    ``"yuyv"``), each with ``strides[0] == step``: padded rows are viewed, not copied. The message
    is duck-typed (``height``, ``width``, ``encoding``, ``step``, ``data``); rclpy is not needed.
    """
    height = _field(msg, "height")
    width = _field(msg, "width")
    step = _field(msg, "step")
    encoding = _field(msg, "encoding")
    data = _field(msg, "data")
    for name, value in (("height", height), ("width", width), ("step", step)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise FrameError(f"{name} must be an integer, got {value!r}")
    if height <= 0 or width <= 0:
        raise FrameError(f"empty image: {width}x{height}")
    if not isinstance(encoding, str):
        raise FrameError(f"encoding must be a string, got {encoding!r}")
    entry = _ROS_ENCODINGS.get(encoding.lower())
    if entry is None:
        supported = ", ".join(sorted(_ROS_ENCODINGS))
        raise FrameError(f"unsupported encoding {encoding!r} (supported: {supported})")
    bpp, channels, fmt = entry
    row_bytes = int(width) * bpp
    if fmt == "yuyv" and width % 2:
        raise FrameError(f"yuyv images need an even width, got {width}")
    if step < row_bytes:
        raise FrameError(f"step {step} is shorter than a row of {width} {encoding} pixels")
    flat = _ros_buffer(data)
    needed = (int(height) - 1) * int(step) + row_bytes
    if flat.size < needed:
        raise FrameError(
            f"data has {flat.size} bytes but a {width}x{height} {encoding} image "
            f"with step {step} needs {needed}"
        )
    base = flat[:needed]
    if channels == 1 or fmt == "yuyv":
        shape: tuple[int, ...] = (int(height), row_bytes)
        strides: tuple[int, ...] = (int(step), 1)
    else:
        shape = (int(height), int(width), channels)
        strides = (int(step), channels, 1)
    view = np.lib.stride_tricks.as_strided(base, shape=shape, strides=strides, writeable=False)
    return view, fmt


def from_ros_image(msg: Any) -> np.ndarray:
    """The grey ``uint8`` frame of a ``sensor_msgs/Image``-shaped message.

    ``mono8`` comes back as a zero-copy view of the message's buffer (padded rows honoured through
    ``step``); colour and YUYV encodings are converted by the Rust ``to_gray`` straight from the
    padded buffer. Bad messages raise :class:`~wheelleg.FrameError` with the reason.
    """
    view, fmt = ros_image_view(msg)
    if fmt is None:
        return view
    return to_gray(view, fmt)
