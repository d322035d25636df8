//! The per-frame kernels of terrain-core: conversion, resize, denoising, ground signature,
//! horizon, landmarks and regions. Each borrows its frames in place ([`crate::frame`]), releases the GIL
//! while the kernel runs and returns frozen objects or numpy arrays that own Rust buffers.

use crate::errors::{config_err, frame_err, guard, terrain_err};
use crate::frame::{
    Layout, copy_into, gray_rows, gray_to_array, labels_into_array, mask_rows, pixel_rows,
};
use crate::regions::PyRegions;
use numpy::{PyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use terrain_core::convert::{self, PixelFormat};
use terrain_core::denoise::{self as tc_denoise, Denoise, DenoiseParams};
use terrain_core::frame::{GrayImage, GrayView, LabelImage};
use terrain_core::ground::{self, GroundParams, GroundSignature, GroundWindow};
use terrain_core::horizon::{self, Horizon, HorizonCriterion, HorizonParams};
use terrain_core::landmarks::{self, LandmarkParams};
use terrain_core::regions::{self, RegionParams, RegionScratch};

/// The ground signature of a frame: mean `A_g` and population standard deviation `s_g` of the
/// grey levels of its ground window (thesis Eq. 2-3), and the window's pixel count.
///
/// Built by hand from `mean` in [0, 255], `std` finite and >= 0 (`ConfigError` otherwise) and
/// `count`, the window's pixels.
#[pyclass(frozen, eq, module = "wheelleg._native", name = "GroundSignature")]
#[derive(Debug, Clone, PartialEq)]
pub struct PySignature {
    /// The Rust value.
    pub inner: GroundSignature,
}

#[pymethods]
impl PySignature {
    /// A signature built by hand (its parameters are described in the class's doc comment:
    /// pyo3 drops this one).
    #[new]
    #[pyo3(signature = (mean, std, count = 0))]
    fn py_new(py: Python<'_>, mean: f64, std: f64, count: u64) -> PyResult<Self> {
        let inner = GroundSignature { mean, std, count };
        inner.validate().map_err(|e| terrain_err(py, e))?;
        Ok(PySignature { inner })
    }

    /// `A_g`: mean grey level of the ground window.
    #[getter]
    fn mean(&self) -> f64 {
        self.inner.mean
    }

    /// `s_g`: population standard deviation of the ground window.
    #[getter]
    fn std(&self) -> f64 {
        self.inner.std
    }

    /// Number of pixels in the window.
    #[getter]
    fn count(&self) -> u64 {
        self.inner.count
    }

    /// `{mean, std, count}` (JSON-ready).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        signature_dict(py, &self.inner)
    }

    fn __repr__(&self) -> String {
        format!(
            "GroundSignature(mean={:.3}, std={:.3}, count={})",
            self.inner.mean, self.inner.std, self.inner.count
        )
    }
}

/// `{mean, std, count}` of a signature.
pub fn signature_dict<'py>(py: Python<'py>, s: &GroundSignature) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mean", s.mean)?;
    d.set_item("std", s.std)?;
    d.set_item("count", s.count)?;
    Ok(d)
}

/// The horizon line: the lowest row where at least `mu1 * width` pixels meet the criterion
/// (thesis Figure 7), and how many did. Rows `0..=row` are backdrop, the rest is ground.
#[pyclass(frozen, eq, hash, module = "wheelleg._native", name = "Horizon")]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PyHorizon {
    /// The Rust value.
    pub inner: Horizon,
}

#[pymethods]
impl PyHorizon {
    /// The horizon row (0 = top).
    #[getter]
    fn row(&self) -> usize {
        self.inner.row
    }

    /// Pixels of that row that met the criterion.
    #[getter]
    fn count(&self) -> usize {
        self.inner.count
    }

    fn __repr__(&self) -> String {
        format!(
            "Horizon(row={}, count={})",
            self.inner.row, self.inner.count
        )
    }
}

/// The horizon criterion named `name` (`"darker"`: the thesis's Figure 7; `"differs"`: outside
/// `A_g +- k s_g`).
pub fn criterion(py: Python<'_>, name: &str, k: f64) -> PyResult<HorizonCriterion> {
    match name {
        "darker" => Ok(HorizonCriterion::Darker),
        "differs" => Ok(HorizonCriterion::Differs { k }),
        other => Err(config_err(
            py,
            format!("criterion must be \"darker\" or \"differs\", got {other:?}"),
        )),
    }
}

/// The ground window of `rows` (None: the bottom sixth, the thesis's 40 of 240 rows).
pub fn ground_params(py: Python<'_>, rows: Option<i64>) -> PyResult<GroundParams> {
    match rows {
        None => Ok(GroundParams::default()),
        Some(n) if n >= 1 => Ok(GroundParams {
            window: GroundWindow::BottomRows(n as usize),
        }),
        Some(n) => Err(config_err(
            py,
            format!("rows must be at least 1 (bottom rows of the ground window), got {n}"),
        )),
    }
}

/// A horizon row given from Python: None or a row inside a frame `height` rows high.
pub fn horizon_row(py: Python<'_>, row: Option<i64>, height: usize) -> PyResult<Option<usize>> {
    match row {
        None => Ok(None),
        Some(r) if r >= 0 && (r as u64) < height as u64 => Ok(Some(r as usize)),
        Some(r) => Err(config_err(
            py,
            format!("horizon_row must be None or a row in 0..{height}, got {r}"),
        )),
    }
}

/// A count-like parameter `name` that must be in `lo..=hi`.
fn ranged(py: Python<'_>, name: &str, value: i64, lo: i64, hi: i64) -> PyResult<i64> {
    if (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(config_err(
            py,
            format!("{name} must be in {lo}..={hi}, got {value}"),
        ))
    }
}

/// Largest image (in pixels) an entry point creates from sizes given by the caller: 2^28
/// (a 16384 x 16384 frame, 256 MiB). Larger sizes are refused with `ConfigError` instead of
/// a failed allocation, which would abort the interpreter.
pub const MAX_OUTPUT_PIXELS: usize = 1 << 28;

/// `Ok` if a `width` x `height` image may be created, else `ConfigError`.
pub fn check_output_size(py: Python<'_>, width: usize, height: usize) -> PyResult<()> {
    match width.checked_mul(height) {
        Some(n) if n <= MAX_OUTPUT_PIXELS => Ok(()),
        _ => Err(config_err(
            py,
            format!(
                "a {width}x{height} image is larger than the {MAX_OUTPUT_PIXELS} pixels \
                 wheelleg creates"
            ),
        )),
    }
}

/// The denoising filter named `name` (the argument `what`): `"off"`, `"box3"`, `"gauss3"`,
/// `"median3"` or `"gauss5"`, else `ConfigError` naming `what`.
pub fn denoise_filter(py: Python<'_>, what: &str, name: &str) -> PyResult<Denoise> {
    Denoise::ALL
        .into_iter()
        .find(|d| d.name() == name)
        .ok_or_else(|| {
            let names: Vec<String> = Denoise::ALL
                .iter()
                .map(|d| format!("\"{}\"", d.name()))
                .collect();
            config_err(
                py,
                format!("{what} must be one of {}, got {name:?}", names.join(", ")),
            )
        })
}

/// The pipeline's denoising rule from the Python keywords `denoise` (None: off),
/// `denoise_min_std` and `denoise_min_noise` (finite, `>= 0`), else `ConfigError` naming the
/// keyword.
pub fn denoise_params(
    py: Python<'_>,
    filter: Option<&str>,
    min_std: f64,
    min_noise: f64,
) -> PyResult<DenoiseParams> {
    let filter = match filter {
        None => Denoise::Off,
        Some(name) => denoise_filter(py, "denoise", name)?,
    };
    for (name, v) in [
        ("denoise_min_std", min_std),
        ("denoise_min_noise", min_noise),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(config_err(
                py,
                format!("{name} must be finite and >= 0, got {v}"),
            ));
        }
    }
    let p = DenoiseParams {
        filter,
        min_relative_std: min_std,
        min_relative_noise: min_noise,
        temporal_frames: 1,
        require_landmarks: false,
    };
    p.validate().map_err(|e| terrain_err(py, e))?;
    Ok(p)
}

/// Runs `f` with this thread's denoising buffer (kept from call to call, so that `out=`
/// calls on frames of one size allocate nothing), or a fresh one when the thread's is in use.
fn with_denoise_buffer<T>(f: impl FnOnce(&mut Option<GrayImage>) -> T) -> T {
    thread_local! {
        static BUFFER: std::cell::RefCell<Option<GrayImage>> = const { std::cell::RefCell::new(None) };
    }
    BUFFER.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buf) => f(&mut buf),
        Err(_) => f(&mut None),
    })
}

/// `frame` filtered by `kind` (`"box3"`: 3x3 mean, `"gauss3"`: 3x3 binomial, `"median3"`: 3x3
/// median, `"gauss5"`: 5x5 binomial, `"off"`: a copy); edges replicated, means rounded half
/// up, every CPU level the same bytes. A new `(H, W)` `uint8` array, or with `out` (a
/// writeable C-contiguous `uint8` array of the frame's shape, `frame` itself included) the
/// result written into `out`, which is returned.
#[pyfunction]
#[pyo3(signature = (frame, kind, out = None))]
pub fn denoise<'py>(
    py: Python<'py>,
    frame: &Bound<'py, PyAny>,
    kind: &str,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    guard(|| {
        let filter = denoise_filter(py, "kind", kind)?;
        let Some(out) = out else {
            let px = gray_rows(frame, "frame")?;
            let view = px.gray_view(py)?;
            let img = py
                .detach(|| tc_denoise::denoise_image(view, filter))
                .map_err(|e| terrain_err(py, e))?;
            return gray_to_array(py, img);
        };
        with_denoise_buffer(|slot| {
            let (w, h) = {
                // The frame is borrowed only for the filter: `out` may be the frame itself.
                let px = gray_rows(frame, "frame")?;
                let view = px.gray_view(py)?;
                let (w, h) = (view.width(), view.height());
                let buf = match slot {
                    Some(buf) => {
                        buf.resize(w, h).map_err(|e| frame_err(py, e.to_string()))?;
                        buf
                    }
                    None => {
                        slot.insert(GrayImage::new(w, h).map_err(|e| frame_err(py, e.to_string()))?)
                    }
                };
                py.detach(|| tc_denoise::denoise(view, buf, filter))
                    .map_err(|e| terrain_err(py, e))?;
                (w, h)
            };
            let buf = slot.as_ref().map(|b| b.as_raw()).unwrap_or_default();
            copy_into(out, "out", "uint8", buf, h, w)
        })
    })
}

/// The standard deviation of the white sensor noise in the rows of `frame` from `first_row` on
/// (Immerkaer's estimator: the mean absolute response to the 3x3 Laplacian difference, times
/// `sqrt(pi / 2) / 6`), as the pipeline's denoising rule measures it in the ground window;
/// None when fewer than 3 rows or 3 columns remain.
#[pyfunction]
#[pyo3(signature = (frame, first_row = 0))]
pub fn noise_sigma(
    py: Python<'_>,
    frame: &Bound<'_, PyAny>,
    first_row: i64,
) -> PyResult<Option<f64>> {
    guard(|| {
        let px = gray_rows(frame, "frame")?;
        let view = px.gray_view(py)?;
        let first = ranged(py, "first_row", first_row, 0, view.height() as i64)? as usize;
        Ok(py.detach(|| tc_denoise::noise_sigma(view, first)))
    })
}

/// Region parameters from Python values.
pub fn region_params(py: Python<'_>, beta: i64, min_area: i64) -> PyResult<RegionParams> {
    let beta = ranged(py, "beta", beta, 0, 255)? as u8;
    let min_area = ranged(py, "min_area", min_area, 1, i64::MAX)? as u64;
    Ok(RegionParams { beta, min_area })
}

/// The ground signature of `frame` over its bottom `rows` rows (default: the bottom sixth).
#[pyfunction]
#[pyo3(signature = (frame, rows = None))]
pub fn ground_signature(
    py: Python<'_>,
    frame: &Bound<'_, PyAny>,
    rows: Option<i64>,
) -> PyResult<PySignature> {
    guard(|| {
        let px = gray_rows(frame, "frame")?;
        let view = px.gray_view(py)?;
        let params = ground_params(py, rows)?;
        let sig = py
            .detach(|| ground::ground_signature(view, &params))
            .map_err(|e| terrain_err(py, e))?;
        Ok(PySignature { inner: sig })
    })
}

/// The horizon of `frame` (thesis Figure 7) for its ground `signature`, or None when no row
/// qualifies. `criterion`: `"darker"` (`A_g (1 - mu2) < p < A_g - s_g`) or `"differs"`
/// (`p` outside `A_g +- k s_g`, `k` standard deviations); a row qualifies when at least
/// `mu1 * width` pixels meet it (`mu1`, `mu2`: fractions in [0, 1]).
#[pyfunction]
#[pyo3(signature = (frame, signature, mu1 = 0.5, mu2 = 0.8, criterion = "darker", k = 2.0))]
pub fn find_horizon(
    py: Python<'_>,
    frame: &Bound<'_, PyAny>,
    signature: PyRef<'_, PySignature>,
    mu1: f64,
    mu2: f64,
    criterion: &str,
    k: f64,
) -> PyResult<Option<PyHorizon>> {
    guard(|| {
        let px = gray_rows(frame, "frame")?;
        let view = px.gray_view(py)?;
        let params = HorizonParams {
            mu1,
            mu2,
            criterion: self::criterion(py, criterion, k)?,
        };
        let sig = signature.inner;
        let h = py
            .detach(|| horizon::find_horizon(view, &sig, &params))
            .map_err(|e| terrain_err(py, e))?;
        Ok(h.map(|inner| PyHorizon { inner }))
    })
}

/// The landmark kernel `kernel` (mask or display image) on `frame`, as a new numpy array.
fn landmark_image<'py, F>(
    py: Python<'py>,
    frame: &Bound<'py, PyAny>,
    signature: &PySignature,
    horizon_row: Option<i64>,
    mu2: f64,
    kernel: F,
) -> PyResult<Bound<'py, PyArray2<u8>>>
where
    F: Fn(
            GrayView<'_>,
            &GroundSignature,
            Option<usize>,
            &LandmarkParams,
        ) -> terrain_core::Result<(GrayImage, usize)>
        + Send
        + Sync,
{
    guard(|| {
        let px = gray_rows(frame, "frame")?;
        let view = px.gray_view(py)?;
        let row = self::horizon_row(py, horizon_row, view.height())?;
        let sig = signature.inner;
        let params = LandmarkParams { mu2 };
        let (img, _) = py
            .detach(|| kernel(view, &sig, row, &params))
            .map_err(|e| terrain_err(py, e))?;
        gray_to_array(py, img)
    })
}

/// The landmark mask of `frame`: 255 where a pixel below `horizon_row` (None: every row) is at
/// most `mu2` times `A_g`, the mean of the ground `signature`, else 0. A new `(H, W)` `uint8`
/// array.
#[pyfunction]
#[pyo3(signature = (frame, signature, horizon_row, mu2 = 0.8))]
pub fn landmark_mask<'py>(
    py: Python<'py>,
    frame: &Bound<'py, PyAny>,
    signature: PyRef<'py, PySignature>,
    horizon_row: Option<i64>,
    mu2: f64,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    landmark_image(
        py,
        frame,
        &signature,
        horizon_row,
        mu2,
        landmarks::landmark_mask_image,
    )
}

/// The thesis's landmark display (Figure 8d) of `frame`: backdrop grey 100 on and above
/// `horizon_row` (None: no backdrop), landmarks (pixels at most `mu2` times `A_g`, the mean of
/// the ground `signature`) black, the rest of the ground at `round(A_g)`. A new `(H, W)`
/// `uint8` array.
#[pyfunction]
#[pyo3(signature = (frame, signature, horizon_row, mu2 = 0.8))]
pub fn landmark_display<'py>(
    py: Python<'py>,
    frame: &Bound<'py, PyAny>,
    signature: PyRef<'py, PySignature>,
    horizon_row: Option<i64>,
    mu2: f64,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    landmark_image(
        py,
        frame,
        &signature,
        horizon_row,
        mu2,
        landmarks::landmark_display_image,
    )
}

/// The horizon-segmented `frame` (thesis Figure 8c): rows 0 to `horizon_row` backdrop grey 100,
/// the ground rows as in `frame`. A new `(H, W)` `uint8` array.
#[pyfunction]
#[pyo3(signature = (frame, horizon_row))]
pub fn horizon_display<'py>(
    py: Python<'py>,
    frame: &Bound<'py, PyAny>,
    horizon_row: Option<i64>,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    guard(|| {
        let px = gray_rows(frame, "frame")?;
        let view = px.gray_view(py)?;
        let row = self::horizon_row(py, horizon_row, view.height())?;
        let mut dst = terrain_core::frame::GrayImage::new(view.width(), view.height())
            .map_err(|e| frame_err(py, e.to_string()))?;
        py.detach(|| horizon::horizon_display(view, row, &mut dst))
            .map_err(|e| terrain_err(py, e))?;
        gray_to_array(py, dst)
    })
}

/// Runs `f` with this thread's [`RegionScratch`] (buffers kept from call to call, so that
/// repeated calls on frames of one size allocate only their results), or a fresh one when
/// the thread's is in use.
fn with_scratch<T>(f: impl FnOnce(&mut RegionScratch) -> T) -> T {
    thread_local! {
        static SCRATCH: std::cell::RefCell<RegionScratch> =
            std::cell::RefCell::new(RegionScratch::default());
    }
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut scratch) => f(&mut scratch),
        Err(_) => f(&mut RegionScratch::default()),
    })
}

/// The result of a region kernel: the table and the label image if asked for.
type RegionsOut<'py> = (PyRegions, Option<Bound<'py, PyArray2<u32>>>);

/// The 8-connected components of `mask` (nonzero = foreground; `uint8` or `bool`), with the
/// mean of `intensity` over each; components smaller than `min_area` are dropped. With
/// `labels` true also a `(H, W)` `uint32` label image (0 = background, regions from 1).
#[pyfunction]
#[pyo3(signature = (mask, intensity, min_area = 1, labels = false))]
pub fn connected_components<'py>(
    py: Python<'py>,
    mask: &Bound<'py, PyAny>,
    intensity: &Bound<'py, PyAny>,
    min_area: i64,
    labels: bool,
) -> PyResult<RegionsOut<'py>> {
    guard(|| {
        let m = mask_rows(mask, "mask")?;
        let i = gray_rows(intensity, "intensity")?;
        let mv = m.gray_view(py)?;
        let iv = i.gray_view(py)?;
        let params = region_params(py, 5, min_area)?;
        let mut out = Vec::new();
        // The label image is allocated and painted once (no clearing pass), then handed to
        // numpy without a copy; the scratch is the thread's, reused from call to call.
        let label_img = py
            .detach(|| {
                with_scratch(|scratch| {
                    if labels {
                        regions::label_components_with(mv, iv, &params, scratch, &mut out).map(Some)
                    } else {
                        regions::connected_components(mv, iv, &params, scratch, &mut out, None)
                            .map(|_| None)
                    }
                })
            })
            .map_err(|e| terrain_err(py, e))?;
        let labels = label_img.map(|l| labels_into_array(py, l)).transpose()?;
        Ok((PyRegions::new(out), labels))
    })
}

/// The thesis's region growing (Section 2.2) over rows `first_row..` of `frame`: a pixel joins
/// a region when 8-connected to it and within `beta` grey levels of its seed; regions smaller
/// than `min_area` are dropped (`first_row`: rows above it are left out). With `labels` true
/// also a `uint32` label image.
#[pyfunction]
#[pyo3(signature = (frame, first_row = 0, beta = 5, min_area = 1, labels = false))]
pub fn grow_regions<'py>(
    py: Python<'py>,
    frame: &Bound<'py, PyAny>,
    first_row: i64,
    beta: i64,
    min_area: i64,
    labels: bool,
) -> PyResult<RegionsOut<'py>> {
    guard(|| {
        let px = gray_rows(frame, "frame")?;
        let view = px.gray_view(py)?;
        let first_row = ranged(py, "first_row", first_row, 0, view.height() as i64)? as usize;
        let params = region_params(py, beta, min_area)?;
        let mut label_img = if labels {
            Some(
                LabelImage::new(view.width(), view.height())
                    .map_err(|e| frame_err(py, e.to_string()))?,
            )
        } else {
            None
        };
        let mut out = Vec::new();
        py.detach(|| {
            let mut scratch = RegionScratch::default();
            regions::grow_regions(
                view,
                first_row,
                &params,
                &mut scratch,
                &mut out,
                label_img.as_mut(),
            )
        })
        .map_err(|e| terrain_err(py, e))?;
        let labels = label_img.map(|l| labels_into_array(py, l)).transpose()?;
        Ok((PyRegions::new(out), labels))
    })
}

/// The pixel format named `name`.
fn pixel_format(py: Python<'_>, name: &str) -> PyResult<PixelFormat> {
    match name {
        "rgb" => Ok(PixelFormat::Rgb8),
        "bgr" => Ok(PixelFormat::Bgr8),
        "rgba" => Ok(PixelFormat::Rgba8),
        "bgra" => Ok(PixelFormat::Bgra8),
        "yuyv" => Ok(PixelFormat::Yuyv),
        other => Err(config_err(
            py,
            format!(
                "format must be one of \"rgb\", \"bgr\", \"rgba\", \"bgra\", \"yuyv\", got {other:?}"
            ),
        )),
    }
}

/// Grey levels of a colour `image`: `"rgb"`/`"bgr"` for `(H, W, 3)`, `"rgba"`/`"bgra"` for
/// `(H, W, 4)` (BT.601 luma, 14-bit fixed point as OpenCV), `"yuyv"` for `(H, 2W)` or
/// `(H, W, 2)` (the Y bytes), as `format` says. Padded rows are read in place. A new `(H, W)`
/// `uint8` array.
#[pyfunction]
#[pyo3(signature = (image, format))]
pub fn to_gray<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    format: &str,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    guard(|| {
        let fmt = pixel_format(py, format)?;
        let px = match fmt {
            PixelFormat::Rgb8 | PixelFormat::Bgr8 => {
                pixel_rows(image, "image", Layout::Interleaved(&[3]), false)?
            }
            PixelFormat::Rgba8 | PixelFormat::Bgra8 => {
                pixel_rows(image, "image", Layout::Interleaved(&[4]), false)?
            }
            PixelFormat::Yuyv => {
                pixel_rows(image, "image", Layout::GrayOrInterleaved(&[2]), false)?
            }
        };
        let row_bytes = px.row_bytes();
        if fmt == PixelFormat::Yuyv && row_bytes % 4 != 0 {
            let shape = image
                .cast::<numpy::PyUntypedArray>()
                .map(|a| crate::frame::tuple_text(a.shape()))
                .unwrap_or_default();
            return Err(frame_err(
                py,
                format!(
                    "`image` in \"yuyv\" needs an even number of pixels per row (4 bytes per 2 \
                     pixels), got {row_bytes} bytes per row (shape {shape})"
                ),
            ));
        }
        let width = row_bytes / fmt.bytes_per_pixel();
        let (height, stride) = (px.height, px.stride);
        let bytes = px.bytes();
        let img = py
            .detach(|| convert::to_gray_image(bytes, width, height, stride, fmt))
            .map_err(|e| terrain_err(py, e))?;
        gray_to_array(py, img)
    })
}

/// `frame` resized to `width` x `height` by exact area averaging (every source pixel weighted
/// by the area it covers, rounded half up). A new `(height, width)` `uint8` array.
#[pyfunction]
#[pyo3(signature = (frame, width, height))]
pub fn resize_area<'py>(
    py: Python<'py>,
    frame: &Bound<'py, PyAny>,
    width: i64,
    height: i64,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    guard(|| {
        let px = gray_rows(frame, "frame")?;
        let view = px.gray_view(py)?;
        let w = ranged(py, "width", width, 1, i32::MAX as i64)? as usize;
        let h = ranged(py, "height", height, 1, i32::MAX as i64)? as usize;
        check_output_size(py, w, h)?;
        let img = py
            .detach(|| convert::resize_area_to(view, w, h))
            .map_err(|e| terrain_err(py, e))?;
        gray_to_array(py, img)
    })
}

/// Adds this module's classes and functions to `m`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySignature>()?;
    m.add_class::<PyHorizon>()?;
    m.add_class::<crate::regions::PyRegion>()?;
    m.add_class::<PyRegions>()?;
    m.add_function(wrap_pyfunction!(ground_signature, m)?)?;
    m.add_function(wrap_pyfunction!(find_horizon, m)?)?;
    m.add_function(wrap_pyfunction!(landmark_mask, m)?)?;
    m.add_function(wrap_pyfunction!(landmark_display, m)?)?;
    m.add_function(wrap_pyfunction!(horizon_display, m)?)?;
    m.add_function(wrap_pyfunction!(connected_components, m)?)?;
    m.add_function(wrap_pyfunction!(grow_regions, m)?)?;
    m.add_function(wrap_pyfunction!(to_gray, m)?)?;
    m.add_function(wrap_pyfunction!(resize_area, m)?)?;
    m.add_function(wrap_pyfunction!(denoise, m)?)?;
    m.add_function(wrap_pyfunction!(noise_sigma, m)?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{class_name, message, with_py};

    #[test]
    fn criteria_by_name() {
        with_py(|py| {
            assert_eq!(
                criterion(py, "darker", 2.0).unwrap(),
                HorizonCriterion::Darker
            );
            assert_eq!(
                criterion(py, "differs", 3.0).unwrap(),
                HorizonCriterion::Differs { k: 3.0 }
            );
            let e = criterion(py, "brighter", 2.0).unwrap_err();
            assert_eq!(class_name(py, &e), "ConfigError");
            assert!(message(py, &e).contains("brighter"));
        });
    }

    #[test]
    fn parameters_out_of_range_are_config_errors() {
        with_py(|py| {
            assert_eq!(ground_params(py, None).unwrap(), GroundParams::default());
            assert_eq!(
                ground_params(py, Some(40)).unwrap().window,
                GroundWindow::BottomRows(40)
            );
            assert_eq!(
                class_name(py, &ground_params(py, Some(0)).unwrap_err()),
                "ConfigError"
            );
            assert_eq!(horizon_row(py, None, 10).unwrap(), None);
            assert_eq!(horizon_row(py, Some(9), 10).unwrap(), Some(9));
            for bad in [-1, 10, i64::MAX] {
                let e = horizon_row(py, Some(bad), 10).unwrap_err();
                assert_eq!(class_name(py, &e), "ConfigError");
            }
            assert_eq!(
                region_params(py, 7, 3).unwrap(),
                RegionParams {
                    beta: 7,
                    min_area: 3
                }
            );
            for (beta, min_area) in [(256, 1), (-1, 1), (5, 0)] {
                let e = region_params(py, beta, min_area).unwrap_err();
                assert_eq!(class_name(py, &e), "ConfigError");
            }
            assert!(pixel_format(py, "bgra").is_ok());
            assert_eq!(
                class_name(py, &pixel_format(py, "BGR").unwrap_err()),
                "ConfigError"
            );
        });
    }

    #[test]
    fn denoise_options_by_name_and_bad_ones_name_their_field() {
        with_py(|py| {
            for d in Denoise::ALL {
                assert_eq!(denoise_filter(py, "kind", d.name()).unwrap(), d);
            }
            let e = denoise_filter(py, "kind", "Box3").unwrap_err();
            assert_eq!(class_name(py, &e), "ConfigError");
            assert!(message(py, &e).starts_with("kind must be one of \"off\", \"box3\""));
            let rule = denoise_params(py, Some("box3"), 0.14, 0.08).unwrap();
            assert_eq!(rule, DenoiseParams::default());
            let off = denoise_params(py, None, 0.14, 0.08).unwrap();
            assert_eq!(off.filter, Denoise::Off);
            for (filter, min_std, min_noise, field) in [
                (Some("box"), 0.1, 0.1, "denoise must"),
                (Some("box3"), -0.1, 0.1, "denoise_min_std must"),
                (None, f64::NAN, 0.1, "denoise_min_std must"),
                (Some("gauss5"), 0.1, f64::INFINITY, "denoise_min_noise must"),
            ] {
                let e = denoise_params(py, filter, min_std, min_noise).unwrap_err();
                assert_eq!(class_name(py, &e), "ConfigError");
                assert!(message(py, &e).starts_with(field), "{}", message(py, &e));
            }
        });
    }

    #[test]
    fn signatures_are_validated() {
        with_py(|py| {
            let s = PySignature::py_new(py, 120.0, 3.5, 10).unwrap();
            assert_eq!((s.mean(), s.std(), s.count()), (120.0, 3.5, 10));
            for (mean, std) in [(-1.0, 1.0), (300.0, 1.0), (100.0, -1.0), (f64::NAN, 1.0)] {
                let e = PySignature::py_new(py, mean, std, 0).unwrap_err();
                assert_eq!(class_name(py, &e), "ConfigError", "{mean} {std}");
            }
        });
    }
}
