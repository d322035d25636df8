//! Over time: the camera model, the immobility detector and its verdicts, the whole per-frame
//! `Pipeline` and its `FrameReport`, and the synthetic scenes for demos and tests.

use crate::errors::{config_err, guard, terrain_err};
use crate::frame::{check_out, copy_into, gray_rows, gray_to_array, labels_to_array, vec_to_array};
use crate::regions::{PyRegions, region_dict};
use crate::vision::{
    PyHorizon, PySignature, criterion, denoise_params, ground_params, region_params, signature_dict,
};
use numpy::ndarray::ArrayView2;
use numpy::{PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList};
use std::sync::{Arc, Mutex, Weak};
use terrain_core::camera::CameraModel;
use terrain_core::denoise::{DenoiseParams, MAX_TEMPORAL_FRAMES};
use terrain_core::frame::{GrayImage, LabelImage};
use terrain_core::ground::GroundSignature;
use terrain_core::horizon::{Horizon, HorizonParams};
use terrain_core::landmarks::LandmarkParams;
use terrain_core::motion::{
    Check, Criterion, DetectorParams, FrameFeatures, ImmobilityDetector, UnknownReason, Verdict,
    VerdictKind,
};
use terrain_core::pipeline::{FrameReport, Pipeline, PipelineParams};
use terrain_core::synth::{Scene, SceneParams};

/// A pinhole camera with a mount height and a downward tilt: pixels to metres on the ground
/// plane and back (thesis Eq. 4-6).
///
/// A `width` x `height` camera with a horizontal field of view `hfov_deg` (degrees), its lens
/// `height_m` metres above the ground, tilted `tilt_deg` degrees down; `ConfigError` for sizes
/// or angles it cannot model.
#[pyclass(frozen, module = "wheelleg._native", name = "CameraModel")]
#[derive(Debug, Clone, Copy)]
pub struct PyCamera {
    /// The Rust value.
    pub inner: CameraModel,
}

#[pymethods]
impl PyCamera {
    /// A camera (its parameters are described in the class's doc comment: pyo3 drops this
    /// one).
    #[new]
    #[pyo3(signature = (width, height, hfov_deg, height_m, tilt_deg))]
    fn py_new(
        py: Python<'_>,
        width: usize,
        height: usize,
        hfov_deg: f64,
        height_m: f64,
        tilt_deg: f64,
    ) -> PyResult<Self> {
        let inner = CameraModel::from_fov(
            width,
            height,
            hfov_deg.to_radians(),
            height_m,
            tilt_deg.to_radians(),
        )
        .map_err(|e| terrain_err(py, e))?;
        Ok(PyCamera { inner })
    }

    /// The thesis's mount (9.4 in high, tilted 38.81 deg down) at `width` x `height` pixels, with a
    /// 50 deg horizontal field of view (an assumption for the Logitech STX).
    #[staticmethod]
    fn thesis(py: Python<'_>, width: usize, height: usize) -> PyResult<Self> {
        let inner = CameraModel::thesis(width, height).map_err(|e| terrain_err(py, e))?;
        Ok(PyCamera { inner })
    }

    /// The ground point `(x forward, y left)` in metres seen at pixel `(u, v)` (`u` the column,
    /// `v` the row), or None at or above the horizon.
    fn pixel_to_ground(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        self.inner.pixel_to_ground(u, v).map(|p| (p.x, p.y))
    }

    /// The pixel `(u, v)` where the ground point `(x, y)` (metres; `x` forward, `y` left)
    /// appears, or None behind the camera.
    fn ground_to_pixel(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        self.inner
            .ground_to_pixel(nalgebra::Point2::new(x, y))
            .map(|p| (p.x, p.y))
    }

    /// The image row (fractional) of the horizon of the ground plane.
    #[getter]
    fn horizon_row(&self) -> f64 {
        self.inner.horizon_row()
    }

    /// Image width in pixels.
    #[getter]
    fn width(&self) -> usize {
        self.inner.intrinsics().width
    }

    /// Image height in pixels.
    #[getter]
    fn height(&self) -> usize {
        self.inner.intrinsics().height
    }

    /// Horizontal field of view in degrees.
    #[getter]
    fn hfov_deg(&self) -> f64 {
        self.inner.intrinsics().hfov().to_degrees()
    }

    /// Lens height above the ground in metres.
    #[getter]
    fn height_m(&self) -> f64 {
        self.inner.mount_height()
    }

    /// Downward tilt in degrees.
    #[getter]
    fn tilt_deg(&self) -> f64 {
        self.inner.tilt().to_degrees()
    }

    /// Focal lengths `(fx, fy)` and principal point `(cx, cy)` in pixels.
    #[getter]
    fn intrinsics(&self) -> (f64, f64, f64, f64) {
        let k = self.inner.intrinsics();
        (k.fx, k.fy, k.cx, k.cy)
    }

    fn __repr__(&self) -> String {
        format!(
            "CameraModel(width={}, height={}, hfov_deg={:.3}, height_m={:.5}, tilt_deg={:.3})",
            self.width(),
            self.height(),
            self.hfov_deg(),
            self.height_m(),
            self.tilt_deg()
        )
    }
}

/// The name of a check outcome.
fn check_name(c: Check) -> &'static str {
    match c {
        Check::Held => "held",
        Check::Failed => "failed",
        Check::Skipped => "skipped",
    }
}

/// The name of a criterion.
fn criterion_name(c: Criterion) -> &'static str {
    match c {
        Criterion::Ground => "ground",
        Criterion::Horizon => "horizon",
        Criterion::Landmarks => "landmarks",
    }
}

/// The name of an unknown reason.
fn reason_name(r: UnknownReason) -> &'static str {
    match r {
        UnknownReason::NoReference => "no_reference",
        UnknownReason::Featureless => "featureless",
        UnknownReason::NoLandmarks => "no_landmarks",
    }
}

/// What the immobility detector concluded about one frame, and why.
///
/// Made by hand, a verdict without evidence (for driving a `ReconfigController` by hand):
/// `kind` is `"moving"`, `"stuck"` or `"unknown"`, for the frame taken at `timestamp`
/// (seconds).
#[pyclass(frozen, module = "wheelleg._native", name = "Verdict")]
#[derive(Debug, Clone)]
pub struct PyVerdict {
    /// The Rust value.
    pub inner: Verdict,
}

impl PyVerdict {
    /// The evidence as a dict.
    fn evidence_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = &self.inner.evidence;
        let d = PyDict::new(py);
        let all = [Criterion::Ground, Criterion::Horizon, Criterion::Landmarks];
        let held: Vec<&str> = all
            .iter()
            .filter(|&&c| e.check(c) == Check::Held)
            .map(|&c| criterion_name(c))
            .collect();
        d.set_item("criteria_held", PyList::new(py, held)?)?;
        d.set_item("first_failed", e.first_failed().map(criterion_name))?;
        d.set_item("reference_age", e.reference_age)?;
        d.set_item("ground", check_name(e.ground))?;
        d.set_item("ground_change", e.ground_change)?;
        d.set_item("horizon", check_name(e.horizon))?;
        d.set_item("horizon_shift_rows", e.horizon_shift_rows)?;
        d.set_item("landmarks", check_name(e.landmarks))?;
        d.set_item("landmarks_current", e.landmarks_current)?;
        d.set_item("landmarks_reference", e.landmarks_reference)?;
        d.set_item("landmarks_matched", e.landmarks_matched)?;
        d.set_item("landmarks_faint", e.landmarks_faint)?;
        d.set_item("median_motion_px", e.median_motion_px)?;
        d.set_item("max_motion_px", e.max_motion_px)?;
        d.set_item("median_motion_m", e.median_motion_m)?;
        d.set_item("reason", self.inner.unknown_reason.map(reason_name))?;
        Ok(d)
    }
}

#[pymethods]
impl PyVerdict {
    /// A verdict without evidence (its parameters are described in the class's doc comment:
    /// pyo3 drops this one).
    #[new]
    pub(crate) fn py_new(py: Python<'_>, kind: &str, timestamp: f64) -> PyResult<Self> {
        let k = match kind {
            "moving" => VerdictKind::Moving,
            "stuck" => VerdictKind::Stuck,
            "unknown" => VerdictKind::Unknown,
            other => {
                return Err(config_err(
                    py,
                    format!("kind must be \"moving\", \"stuck\" or \"unknown\", got {other:?}"),
                ));
            }
        };
        if !timestamp.is_finite() {
            return Err(config_err(
                py,
                format!("timestamp must be finite seconds, got {timestamp}"),
            ));
        }
        Ok(PyVerdict {
            inner: Verdict::new(k, timestamp),
        })
    }

    /// `"moving"`, `"stuck"` or `"unknown"`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind.name()
    }

    /// Timestamp (seconds, the caller's clock) of the frame judged.
    #[getter]
    fn timestamp(&self) -> f64 {
        self.inner.timestamp
    }

    /// Why the verdict is `"unknown"` (`"no_reference"`, `"featureless"`, `"no_landmarks"`),
    /// else None.
    #[getter]
    fn reason(&self) -> Option<&'static str> {
        self.inner.unknown_reason.map(reason_name)
    }

    /// The evidence, a dict: `criteria_held` (list of `"ground"`, `"horizon"`, `"landmarks"`),
    /// `first_failed`, `reference_age` (s), each criterion's outcome (`"held"`, `"failed"`,
    /// `"skipped"`) and measure (`ground_change`, `horizon_shift_rows`), landmark counts
    /// (`landmarks_current`, `landmarks_reference`, `landmarks_matched`, `landmarks_faint`: the
    /// current frame's regions left out as too faint), `median_motion_px`,
    /// `max_motion_px`, `median_motion_m` (with a camera) and `reason`.
    #[getter]
    fn evidence<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.evidence_dict(py)
    }

    /// `{kind, timestamp, evidence}` (JSON-ready).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("kind", self.kind())?;
        d.set_item("timestamp", self.inner.timestamp)?;
        d.set_item("evidence", self.evidence_dict(py)?)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        match self.inner.unknown_reason {
            Some(r) => format!(
                "Verdict(kind='{}', timestamp={:?}, reason='{}')",
                self.kind(),
                self.inner.timestamp,
                reason_name(r)
            ),
            None => format!(
                "Verdict(kind='{}', timestamp={:?})",
                self.kind(),
                self.inner.timestamp
            ),
        }
    }
}

/// Detector parameters from the Python keyword arguments shared by `ImmobilityDetector` and
/// `Pipeline`.
#[allow(clippy::too_many_arguments)]
fn detector_params(
    py: Python<'_>,
    tau: f64,
    alpha: f64,
    horizon_tolerance: f64,
    landmark_tolerance: f64,
    match_radius: f64,
    min_area_ratio: f64,
    min_landmark_area: i64,
    max_landmarks: i64,
    max_unmatched_landmarks: i64,
    min_landmark_contrast: f64,
    require_landmarks: bool,
    history_len: i64,
) -> PyResult<DetectorParams> {
    let count = |name: &str, v: i64| -> PyResult<usize> {
        usize::try_from(v).map_err(|_| config_err(py, format!("{name} must be >= 0, got {v}")))
    };
    let p = DetectorParams {
        tau,
        alpha,
        horizon_tolerance_rows: horizon_tolerance,
        landmark_tolerance_px: landmark_tolerance,
        match_radius_px: match_radius,
        min_area_ratio,
        min_landmark_area: count("min_landmark_area", min_landmark_area)? as u64,
        max_landmarks: count("max_landmarks", max_landmarks)?,
        min_landmark_contrast,
        max_unmatched_landmarks: count("max_unmatched_landmarks", max_unmatched_landmarks)?,
        require_landmarks,
        history_len: count("history_len", history_len)?,
    };
    p.validate().map_err(|e| terrain_err(py, e))?;
    Ok(p)
}

/// The immobility detector (thesis Section 2.2): compares each frame with the newest one at
/// least `tau` seconds older and says `"moving"`, `"stuck"` or `"unknown"`.
///
/// Timestamps are the caller's (seconds, finite and non-decreasing). Not shareable between
/// threads while in use: give each thread its own.
///
/// The defaults are the thesis's values but for `max_unmatched_landmarks` and
/// `min_landmark_contrast`, measured on the digital twin. Bad values raise `ConfigError`.
///
/// - `tau`: seconds back to the frame compared (thesis: 5).
/// - `alpha`: the largest change of the ground mean `A_g` (grey levels) that still counts as
///   no movement (criterion 1; thesis: 2).
/// - `horizon_tolerance`: rows the horizon may move and still count as unmoved (criterion 2).
/// - `landmark_tolerance`: pixels a matched landmark's centroid may move and still count as
///   unmoved (criterion 3).
/// - `match_radius`: the largest centroid distance (pixels) at which landmarks of the two
///   frames may be paired; `min_area_ratio`: the smallest `min(area) / max(area)` of a pair.
/// - `min_landmark_area`: landmark regions smaller than this (pixels) are ignored;
///   `max_landmarks`: how many of the largest are compared (1-64).
/// - `max_unmatched_landmarks`: landmarks without a partner that criterion 3 tolerates once a
///   pair matched (thesis: 0).
/// - `min_landmark_contrast` (keyword-only): a region counts as a landmark only if its mean
///   grey is at most `(1 - min_landmark_contrast) * A_g`, in [0, 1] (thesis: 0), so regions
///   just under the landmark threshold, which flicker with the sensor noise, do not read as
///   motion of a stalled rover.
/// - `require_landmarks`: a scene with a horizon but no landmark is `"unknown"` rather than
///   judged by the horizon alone.
/// - `history_len`: frame summaries kept to span `tau` (2-65536).
/// - `camera`: a `CameraModel`, to report landmark motion in metres.
#[pyclass(module = "wheelleg._native", name = "ImmobilityDetector")]
pub struct PyDetector {
    inner: ImmobilityDetector,
}

#[pymethods]
impl PyDetector {
    /// A detector (its parameters are described in the class's doc comment: pyo3 drops this
    /// one).
    #[new]
    #[pyo3(signature = (
        tau = 5.0, alpha = 2.0, horizon_tolerance = 2.0, landmark_tolerance = 2.0,
        match_radius = 12.0, min_area_ratio = 0.5, min_landmark_area = 10, max_landmarks = 16,
        max_unmatched_landmarks = 2, require_landmarks = false, history_len = 64, camera = None,
        *, min_landmark_contrast = 0.25
    ))]
    #[allow(clippy::too_many_arguments)]
    fn py_new(
        py: Python<'_>,
        tau: f64,
        alpha: f64,
        horizon_tolerance: f64,
        landmark_tolerance: f64,
        match_radius: f64,
        min_area_ratio: f64,
        min_landmark_area: i64,
        max_landmarks: i64,
        max_unmatched_landmarks: i64,
        require_landmarks: bool,
        history_len: i64,
        camera: Option<PyRef<'_, PyCamera>>,
        min_landmark_contrast: f64,
    ) -> PyResult<Self> {
        guard(|| {
            let params = detector_params(
                py,
                tau,
                alpha,
                horizon_tolerance,
                landmark_tolerance,
                match_radius,
                min_area_ratio,
                min_landmark_area,
                max_landmarks,
                max_unmatched_landmarks,
                min_landmark_contrast,
                require_landmarks,
                history_len,
            )?;
            let inner = match camera {
                Some(c) => ImmobilityDetector::with_camera(params, c.inner),
                None => ImmobilityDetector::new(params),
            }
            .map_err(|e| terrain_err(py, e))?;
            Ok(PyDetector { inner })
        })
    }

    /// Judges the frame at `timestamp` with its ground `signature`, `horizon_row` (None when
    /// none) and landmark `regions` (None: no landmarks).
    #[pyo3(signature = (timestamp, signature, horizon_row, regions = None))]
    fn update(
        &mut self,
        py: Python<'_>,
        timestamp: f64,
        signature: PyRef<'_, PySignature>,
        horizon_row: Option<i64>,
        regions: Option<PyRef<'_, PyRegions>>,
    ) -> PyResult<PyVerdict> {
        guard(|| {
            let horizon = match horizon_row {
                None => None,
                Some(r) => Some(usize::try_from(r).map_err(|_| {
                    config_err(py, format!("horizon_row must be None or >= 0, got {r}"))
                })?),
            };
            let landmarks = regions.as_ref().map(|r| r.items()).unwrap_or(&[]);
            let features = FrameFeatures {
                timestamp,
                signature: signature.inner,
                horizon,
                landmarks,
            };
            let inner = &mut self.inner;
            let v = py
                .detach(|| inner.update(&features))
                .map_err(|e| terrain_err(py, e))?;
            Ok(PyVerdict { inner: v })
        })
    }

    /// Forgets the history (after a reconfiguration): `"unknown"` until a frame `tau` old
    /// exists again.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// `tau`: how far back (seconds) the reference frame is.
    #[getter]
    fn tau(&self) -> f64 {
        self.inner.params().tau
    }

    /// `alpha`: largest ground-mean change (grey levels) still read as "not moving".
    #[getter]
    fn alpha(&self) -> f64 {
        self.inner.params().alpha
    }

    /// Frames stored in the history.
    #[getter]
    fn stored(&self) -> usize {
        self.inner.stored()
    }
}

/// What `Pipeline.process` found in one frame.
///
/// Built per call, so it holds plain Rust values; the region table is made at once (it owns
/// the regions, its numpy columns are built on first access) and the signature, horizon and
/// verdict objects on first access: a report with hundreds of regions is one Rust copy of
/// the regions and two Python objects.
#[pyclass(frozen, module = "wheelleg._native", name = "FrameReport")]
pub struct PyFrameReport {
    timestamp: f64,
    signature: GroundSignature,
    horizon: Option<Horizon>,
    landmark_pixels: usize,
    verdict: Verdict,
    regions: Py<PyRegions>,
    signature_obj: PyOnceLock<Py<PySignature>>,
    horizon_obj: PyOnceLock<Option<Py<PyHorizon>>>,
    verdict_obj: PyOnceLock<Py<PyVerdict>>,
}

impl PyFrameReport {
    /// The Python view of a report (one copy of its regions).
    fn new(py: Python<'_>, r: &FrameReport) -> PyResult<Self> {
        Ok(PyFrameReport {
            timestamp: r.timestamp,
            signature: r.signature,
            horizon: r.horizon,
            landmark_pixels: r.landmark_pixels,
            verdict: r.verdict,
            regions: Py::new(py, PyRegions::new(r.regions.clone()))?,
            signature_obj: PyOnceLock::new(),
            horizon_obj: PyOnceLock::new(),
            verdict_obj: PyOnceLock::new(),
        })
    }

    /// The verdict object, made on first use.
    fn verdict_obj<'py>(&self, py: Python<'py>) -> PyResult<&Py<PyVerdict>> {
        self.verdict_obj.get_or_try_init(py, || {
            Py::new(
                py,
                PyVerdict {
                    inner: self.verdict,
                },
            )
        })
    }
}

#[pymethods]
impl PyFrameReport {
    /// The frame's timestamp (seconds, the caller's clock).
    #[getter]
    fn timestamp(&self) -> f64 {
        self.timestamp
    }

    /// The ground signature.
    #[getter]
    fn signature(&self, py: Python<'_>) -> PyResult<Py<PySignature>> {
        let obj = self.signature_obj.get_or_try_init(py, || {
            Py::new(
                py,
                PySignature {
                    inner: self.signature,
                },
            )
        })?;
        Ok(obj.clone_ref(py))
    }

    /// The horizon, None when only ground is in view.
    #[getter]
    fn horizon(&self, py: Python<'_>) -> PyResult<Option<Py<PyHorizon>>> {
        let obj = self.horizon_obj.get_or_try_init(py, || {
            self.horizon
                .map(|h| Py::new(py, PyHorizon { inner: h }))
                .transpose()
        })?;
        Ok(obj.as_ref().map(|h| h.clone_ref(py)))
    }

    /// Landmark pixels below the horizon.
    #[getter]
    fn landmark_pixels(&self) -> usize {
        self.landmark_pixels
    }

    /// The landmark regions (region `i` has label `i + 1` in `Pipeline.labels()`).
    #[getter]
    fn regions(&self, py: Python<'_>) -> Py<PyRegions> {
        self.regions.clone_ref(py)
    }

    /// The detector's verdict.
    #[getter]
    fn verdict(&self, py: Python<'_>) -> PyResult<Py<PyVerdict>> {
        Ok(self.verdict_obj(py)?.clone_ref(py))
    }

    /// The report as plain numbers (JSON-ready): `timestamp`, `signature`, `horizon`,
    /// `landmark_pixels`, `region_count`, `regions` (list of dicts), `verdict`.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("timestamp", self.timestamp)?;
        d.set_item("signature", signature_dict(py, &self.signature)?)?;
        match self.horizon {
            Some(h) => {
                let hd = PyDict::new(py);
                hd.set_item("row", h.row)?;
                hd.set_item("count", h.count)?;
                d.set_item("horizon", hd)?;
            }
            None => d.set_item("horizon", py.None())?,
        }
        let items = self.regions.get().items();
        d.set_item("landmark_pixels", self.landmark_pixels)?;
        d.set_item("region_count", items.len())?;
        let regions: PyResult<Vec<_>> = items.iter().map(|x| region_dict(py, x)).collect();
        d.set_item("regions", PyList::new(py, regions?)?)?;
        d.set_item("verdict", self.verdict_obj(py)?.get().to_dict(py)?)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "FrameReport(timestamp={:?}, horizon={}, landmark_pixels={}, regions={}, verdict='{}')",
            self.timestamp,
            self.horizon
                .map(|h| h.row.to_string())
                .unwrap_or_else(|| "None".into()),
            self.landmark_pixels,
            self.regions.get().items().len(),
            self.verdict.kind.name()
        )
    }
}

/// How many label buffers whose views are gone a pipeline keeps for its next views: two are
/// enough for a loop that keeps the previous frame's view while the next frame is processed.
const LABEL_POOL: usize = 2;

/// A pipeline's label buffers that no numpy view uses any more, shared with the
/// [`LabelBuffer`]s it handed out (they give their buffer back when their last view goes).
#[derive(Debug, Default)]
struct LabelPool(Mutex<Vec<LabelImage>>);

impl LabelPool {
    /// A buffer from the pool, if any.
    fn take(&self) -> Option<LabelImage> {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).pop()
    }

    /// Keeps `buf` for a later view, unless the pool is full.
    fn put(&self, buf: LabelImage) {
        let mut spares = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if spares.len() < LABEL_POOL {
            spares.push(buf);
        }
    }
}

/// The memory behind the read-only arrays of `Pipeline.labels_view()`: one frame's label
/// image, never written after it is made. It is the arrays' `base`, so it lives as long as
/// any view of it (slices included), even after the pipeline; then its buffer goes back to
/// the pipeline's pool (or is freed when the pipeline is gone).
#[pyclass(frozen, module = "wheelleg._native", name = "_LabelBuffer")]
struct LabelBuffer {
    image: Option<LabelImage>,
    pool: Weak<LabelPool>,
}

impl LabelBuffer {
    /// The label image (always there until the buffer is dropped).
    fn image(&self) -> Option<&LabelImage> {
        self.image.as_ref()
    }
}

impl Drop for LabelBuffer {
    fn drop(&mut self) {
        if let (Some(buf), Some(pool)) = (self.image.take(), self.pool.upgrade()) {
            pool.put(buf);
        }
    }
}

/// A new read-only `(H, W)` `uint32` array over `owner`'s label image, with `owner` as its
/// base: no copy.
fn label_view<'py>(owner: &Bound<'py, LabelBuffer>) -> PyResult<Bound<'py, PyArray2<u32>>> {
    let py = owner.py();
    let Some(img) = owner.get().image() else {
        return Err(crate::errors::new_err(
            py,
            crate::errors::Kind::Wheelleg,
            "internal error: a label buffer without labels".to_owned(),
        ));
    };
    let view = ArrayView2::from_shape((img.height(), img.width()), img.as_raw()).map_err(|e| {
        crate::errors::new_err(
            py,
            crate::errors::Kind::Wheelleg,
            format!("internal error: label buffer of the wrong size: {e}"),
        )
    })?;
    // SAFETY: the array points into `owner`'s label image, which `owner` (the array's base,
    // kept alive by it) never writes, moves or frees while it lives: `LabelBuffer` is frozen
    // and only its `Drop` takes the image out.
    let arr = unsafe { PyArray2::borrow_from_array(&view, owner.clone().into_any()) };
    // Read-only: and since its base is not a writeable array numpy refuses to make it
    // writeable again (`setflags(write=True)` raises).
    drop(arr.try_readwrite()?.make_nonwriteable());
    Ok(arr)
}

/// The whole per-frame pipeline (ground signature, horizon, landmarks, regions, verdict),
/// reusing its buffers from frame to frame. Defaults are the thesis's values, but for the
/// detector's `max_unmatched_landmarks` and `min_landmark_contrast` (see `ImmobilityDetector`).
///
/// One pipeline per thread: `process` releases the GIL, and a second thread calling into the
/// same pipeline meanwhile gets a `RuntimeError` (already borrowed).
///
/// Every parameter is keyword-only; bad values raise `ConfigError`.
///
/// - `mu1`, `mu2`, `criterion`, `k`: the horizon (thesis Figure 7, as `find_horizon`): the
///   lowest row where at least `mu1 * width` pixels meet the criterion (`"darker"`:
///   `A_g (1 - mu2) < p < A_g - s_g`; `"differs"`: `p` outside `A_g +- k s_g`), `A_g` and `s_g`
///   being the ground window's mean and standard deviation.
/// - `ground_rows`: the ground window, the bottom rows (None: the bottom sixth).
/// - `landmark_mu2`: the landmark threshold, a landmark pixel being at most `landmark_mu2 * A_g`
///   (None: `mu2`).
/// - `beta`: unused by the landmark labelling, accepted for symmetry with `grow_regions`;
///   `min_area`: the smallest landmark region (pixels).
/// - `tau`, `alpha`, `horizon_tolerance`, `landmark_tolerance`, `match_radius`,
///   `min_area_ratio`, `min_landmark_area`, `max_landmarks`, `max_unmatched_landmarks`,
///   `min_landmark_contrast`, `require_landmarks`, `history_len`, `camera`: the detector's, as
///   `ImmobilityDetector` (`help(wheelleg.ImmobilityDetector)` explains each).
/// - `want_labels` / `want_display`: keep each frame's label image / Figure 8d display
///   (`labels()`, `labels_view()`, `landmark_display()`).
/// - `denoise`: None or `"off"` (the thesis: no filter), or a filter (`"box3"`, `"gauss3"`,
///   `"median3"`, `"gauss5"`, as `denoise()`) run on the frames whose raw ground window is
///   noisy: its standard deviation `s_g` at least `denoise_min_std` times `A_g`, and then the
///   sensor noise (`noise_sigma` of the ground window) at least `denoise_min_noise` times
///   `A_g`. The filtered frame then gives every result (signature, horizon, landmarks,
///   regions, images). The defaults (0.14, 0.08) are the rule measured on the twin (a 3x3 box
///   on its 5 % light, never on 50 % and 100 %); both 0 filter every frame.
/// - `denoise_temporal`: average the filtered frames over this many frames (an exponential
///   moving average; a power of two up to 64; 1, the default: none), which a stalled rover's
///   static view allows; `denoise_require_landmarks`: on filtered frames a verdict needs
///   landmarks (a horizon alone gives `"unknown"`: in dim light it is where the rover's own
///   light fades). `denoise="box3", denoise_temporal=8, denoise_require_landmarks=True` is
///   terrain-core's `DenoiseParams::low_light()`, measured on the twin's 5 % light.
#[pyclass(module = "wheelleg._native", name = "Pipeline")]
pub struct PyPipeline {
    inner: Pipeline,
    /// The last frame's labels as handed to numpy by `labels_view` (made on its first call
    /// after the frame; dropped by the next `process`, the views keep it alive).
    view: Option<Py<LabelBuffer>>,
    /// Label buffers that no view uses any more.
    pool: Arc<LabelPool>,
}

impl PyPipeline {
    /// The last frame's label image (handed to the views, or still the Rust pipeline's), or
    /// None.
    fn last_labels(&self) -> Option<&LabelImage> {
        match &self.view {
            Some(owner) => owner.get().image(),
            None => self.inner.label_image(),
        }
    }

    /// Before a frame: forget the last frame's view buffer (its views keep it alive; with none
    /// left, it goes back to the pool now) and give the Rust pipeline a buffer from the pool
    /// if it handed its own to the views.
    fn new_frame(&mut self) {
        self.view = None;
        if let Some(buf) = self.pool.take()
            && let Some(unused) = self.inner.give_label_buffer(buf)
        {
            self.pool.put(unused);
        }
    }
}

#[pymethods]
impl PyPipeline {
    /// A pipeline (its parameters are described in the class's doc comment: pyo3 drops this
    /// one).
    #[new]
    #[pyo3(signature = (
        *, mu1 = 0.5, mu2 = 0.8, criterion = "darker", k = 2.0, ground_rows = None,
        landmark_mu2 = None, beta = 5, min_area = 1, tau = 5.0, alpha = 2.0,
        horizon_tolerance = 2.0, landmark_tolerance = 2.0, match_radius = 12.0,
        min_area_ratio = 0.5, min_landmark_area = 10, max_landmarks = 16,
        max_unmatched_landmarks = 2, min_landmark_contrast = 0.25, require_landmarks = false,
        history_len = 64, camera = None, want_labels = false, want_display = false, denoise = None,
        denoise_min_std = 0.14, denoise_min_noise = 0.08, denoise_temporal = 1,
        denoise_require_landmarks = false
    ))]
    #[allow(clippy::too_many_arguments)]
    fn py_new(
        py: Python<'_>,
        mu1: f64,
        mu2: f64,
        criterion: &str,
        k: f64,
        ground_rows: Option<i64>,
        landmark_mu2: Option<f64>,
        beta: i64,
        min_area: i64,
        tau: f64,
        alpha: f64,
        horizon_tolerance: f64,
        landmark_tolerance: f64,
        match_radius: f64,
        min_area_ratio: f64,
        min_landmark_area: i64,
        max_landmarks: i64,
        max_unmatched_landmarks: i64,
        min_landmark_contrast: f64,
        require_landmarks: bool,
        history_len: i64,
        camera: Option<PyRef<'_, PyCamera>>,
        want_labels: bool,
        want_display: bool,
        denoise: Option<&str>,
        denoise_min_std: f64,
        denoise_min_noise: f64,
        denoise_temporal: i64,
        denoise_require_landmarks: bool,
    ) -> PyResult<Self> {
        guard(|| {
            let params = PipelineParams {
                ground: ground_params(py, ground_rows)?,
                horizon: HorizonParams {
                    mu1,
                    mu2,
                    criterion: self::criterion(py, criterion, k)?,
                },
                landmarks: LandmarkParams {
                    mu2: landmark_mu2.unwrap_or(mu2),
                },
                regions: region_params(py, beta, min_area)?,
                detector: detector_params(
                    py,
                    tau,
                    alpha,
                    horizon_tolerance,
                    landmark_tolerance,
                    match_radius,
                    min_area_ratio,
                    min_landmark_area,
                    max_landmarks,
                    max_unmatched_landmarks,
                    min_landmark_contrast,
                    require_landmarks,
                    history_len,
                )?,
                camera: camera.map(|c| c.inner),
                denoise: DenoiseParams {
                    temporal_frames: temporal_frames(py, denoise_temporal)?,
                    require_landmarks: denoise_require_landmarks,
                    ..denoise_params(py, denoise, denoise_min_std, denoise_min_noise)?
                },
                display_image: want_display,
                label_image: want_labels,
            };
            let inner = Pipeline::new(params).map_err(|e| terrain_err(py, e))?;
            Ok(PyPipeline {
                inner,
                view: None,
                pool: Arc::default(),
            })
        })
    }

    /// Processes `frame` (2-D `uint8`, read in place) taken at `timestamp` (seconds, finite and
    /// non-decreasing) and returns its report. On an error the frame is dropped and the
    /// detector is unchanged.
    fn process(
        &mut self,
        py: Python<'_>,
        frame: &Bound<'_, PyAny>,
        timestamp: f64,
    ) -> PyResult<PyFrameReport> {
        guard(|| {
            let px = gray_rows(frame, "frame")?;
            let view = px.gray_view(py)?;
            self.new_frame();
            let inner = &mut self.inner;
            let report = py
                .detach(|| inner.process(view, timestamp))
                .map_err(|e| terrain_err(py, e))?;
            PyFrameReport::new(py, report)
        })
    }

    /// For the benches (`benches/compare_opencv.py`): `process`, plus the nanoseconds the Rust
    /// `Pipeline::process` call took, timed inside the binding (GIL released). The time of
    /// this call seen from Python minus those nanoseconds is what the binding adds per call.
    fn _process_ns(
        &mut self,
        py: Python<'_>,
        frame: &Bound<'_, PyAny>,
        timestamp: f64,
    ) -> PyResult<(PyFrameReport, u64)> {
        guard(|| {
            let px = gray_rows(frame, "frame")?;
            let view = px.gray_view(py)?;
            self.new_frame();
            let inner = &mut self.inner;
            let (report, took) = py.detach(|| {
                let t0 = std::time::Instant::now();
                let report = inner.process(view, timestamp);
                (report, t0.elapsed())
            });
            let report = report.map_err(|e| terrain_err(py, e))?;
            let ns = u64::try_from(took.as_nanos()).unwrap_or(u64::MAX);
            Ok((PyFrameReport::new(py, report)?, ns))
        })
    }

    /// Forgets the detector's history (after a reconfiguration).
    fn reset_detector(&mut self) {
        self.inner.reset_detector();
    }

    /// The last frame's landmark mask (255 / 0), or None before the first frame (or after a
    /// frame that failed). A new array, or with `out` (a writeable C-contiguous `uint8` array
    /// of the frame's shape) copied into `out`, which is returned: no allocation per frame.
    /// Either way the array is the caller's: the next frame never changes it.
    #[pyo3(signature = (out = None))]
    fn landmark_mask<'py>(
        &self,
        py: Python<'py>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Option<Bound<'py, PyArray2<u8>>>> {
        guard(|| gray_out(py, self.inner.landmark_mask(), out, "out"))
    }

    /// The last frame's landmark display (Figure 8d), or None unless the pipeline was made
    /// with `want_display=True` and a frame was processed. A new array, or copied into `out`
    /// as for `landmark_mask`.
    #[pyo3(signature = (out = None))]
    fn landmark_display<'py>(
        &self,
        py: Python<'py>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Option<Bound<'py, PyArray2<u8>>>> {
        guard(|| gray_out(py, self.inner.display_image(), out, "out"))
    }

    /// The last frame's `uint32` label image (region `i` has label `i + 1`), or None unless the
    /// pipeline was made with `want_labels=True` and a frame was processed. A new array, or
    /// with `out` (a writeable C-contiguous `uint32` array of the frame's shape) copied into
    /// `out`, which is returned: reusing one `out` from frame to frame allocates nothing (a
    /// fresh 4-bytes-a-pixel array per frame can page-fault on every frame at 1080p). Either
    /// way the array is the caller's: the next frame never changes it. When None is returned
    /// `out` is left as it was (but an `out` that is not a 2-D `uint32` array still raises).
    #[pyo3(signature = (out = None))]
    fn labels<'py>(
        &self,
        py: Python<'py>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Option<Bound<'py, PyArray2<u32>>>> {
        guard(|| match (self.last_labels(), out) {
            (Some(l), Some(o)) => {
                copy_into(o, "out", "uint32", l.as_raw(), l.height(), l.width()).map(Some)
            }
            (Some(l), None) => labels_to_array(py, l).map(Some),
            (None, Some(o)) => check_out::<u32>(o, "out", "uint32").map(|()| None),
            (None, None) => Ok(None),
        })
    }

    /// The last frame's `uint32` label image as a read-only array, without a copy, or None
    /// (as for `labels`). The array's memory belongs to that frame: the next `process` never
    /// changes it, and it outlives the pipeline (slices of it keep it alive too; `copy()` it
    /// to write). The first call after a frame takes the pipeline's own label buffer, and the
    /// next frame is painted into another one; later calls for the frame share it. Once every
    /// view of a buffer is gone the buffer is reused for a later frame, so a loop that keeps
    /// only the last frame's views allocates nothing.
    fn labels_view<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<u32>>>> {
        guard(|| {
            if self.view.is_none() {
                let Some(image) = self.inner.take_label_image() else {
                    return Ok(None);
                };
                let owner = LabelBuffer {
                    image: Some(image),
                    pool: Arc::downgrade(&self.pool),
                };
                self.view = Some(Py::new(py, owner)?);
            }
            match &self.view {
                Some(owner) => label_view(owner.bind(py)).map(Some),
                None => Ok(None),
            }
        })
    }

    /// The filter named by `denoise` (`"off"` when the pipeline never denoises).
    #[getter]
    fn denoise(&self) -> &'static str {
        self.inner.params().denoise.filter.name()
    }

    /// `denoise_temporal`: the frames the filtered frames are averaged over (1: none).
    #[getter]
    fn denoise_temporal(&self) -> u32 {
        self.inner.params().denoise.temporal_frames
    }

    /// `denoise_require_landmarks`: whether a verdict on a filtered frame needs landmarks.
    #[getter]
    fn denoise_require_landmarks(&self) -> bool {
        self.inner.params().denoise.require_landmarks
    }

    /// The report of the last frame processed without error, or None.
    fn last_report(&self, py: Python<'_>) -> PyResult<Option<PyFrameReport>> {
        self.inner
            .report()
            .map(|r| PyFrameReport::new(py, r))
            .transpose()
    }
}

/// The pipeline's `img` (if any) in a new numpy array, or copied into `out` (the pipeline
/// keeps its own buffer for the next frame). Without an image, a wrong `out` still raises.
fn gray_out<'py>(
    py: Python<'py>,
    img: Option<&GrayImage>,
    out: Option<&Bound<'py, PyAny>>,
    what: &str,
) -> PyResult<Option<Bound<'py, PyArray2<u8>>>> {
    match (img, out) {
        (Some(m), Some(o)) => {
            copy_into(o, what, "uint8", m.as_raw(), m.height(), m.width()).map(Some)
        }
        (Some(m), None) => vec_to_array(py, m.as_raw().to_vec(), m.height(), m.width()).map(Some),
        (None, Some(o)) => check_out::<u8>(o, what, "uint8").map(|()| None),
        (None, None) => Ok(None),
    }
}

/// A seeded synthetic terrain scene: a backdrop, textured ground and rocks, rendered as the
/// rover would see it after driving `offset` metres forward.
#[pyclass(frozen, module = "wheelleg._native", name = "SyntheticScene")]
pub struct PyScene {
    inner: Scene,
}

#[pymethods]
impl PyScene {
    /// The view after `offset` metres of forward travel, with sensor noise seeded by
    /// `frame_seed`: a new `(height, width)` `uint8` array.
    #[pyo3(signature = (offset = 0.0, frame_seed = 0))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        offset: f64,
        frame_seed: u64,
    ) -> PyResult<Bound<'py, PyArray2<u8>>> {
        guard(|| {
            let scene = &self.inner;
            let img = py
                .detach(|| scene.render_image(offset, frame_seed))
                .map_err(|e| terrain_err(py, e))?;
            gray_to_array(py, img)
        })
    }

    /// Image width in pixels.
    #[getter]
    fn width(&self) -> usize {
        self.inner.params().width
    }

    /// Image height in pixels.
    #[getter]
    fn height(&self) -> usize {
        self.inner.params().height
    }

    /// The backdrop's last row (None: ground only).
    #[getter]
    fn horizon_row(&self) -> Option<usize> {
        self.inner.params().horizon_row
    }

    /// Number of rocks in the scene.
    #[getter]
    fn rocks(&self) -> usize {
        self.inner.rocks().len()
    }

    fn __repr__(&self) -> String {
        let p = self.inner.params();
        format!(
            "SyntheticScene(width={}, height={}, horizon_row={:?}, rocks={}, seed={})",
            p.width,
            p.height,
            p.horizon_row,
            self.inner.rocks().len(),
            p.seed
        )
    }
}

/// A seeded synthetic scene of `width` x `height` pixels (terrain-core's `synth`). Unset
/// options keep the generator's defaults; `featureless` true gives ground only, no backdrop
/// and no rocks (the thesis's "no surroundings" case); `backdrop` false removes the backdrop.
///
/// - `seed`: the rock layout and the ground texture.
/// - `horizon_row`: the skyline, rows `0..=horizon_row` being backdrop (above the centre row).
/// - `ground_level`, `sky_level`, `rock_level`: the grey levels of the ground (its mean), the
///   backdrop and the rocks; `ground_noise`: the amplitude of the ground texture, uniform in
///   `ground_level +- ground_noise`.
/// - `rocks`: how many rocks lie in the strip 0.3-6.3 m ahead of the start (at most 10 000).
/// - `sensor_noise`: the standard deviation of the per-frame sensor noise (grey levels), added
///   after the lighting `gain` (1: the scene as specified).
#[pyfunction]
#[pyo3(signature = (
    width, height, seed = 0, *, horizon_row = None, backdrop = true, featureless = false,
    ground_level = None, ground_noise = None, sky_level = None, rock_level = None, rocks = None,
    sensor_noise = None, gain = None
))]
#[allow(clippy::too_many_arguments)]
pub fn synth_scene(
    py: Python<'_>,
    width: usize,
    height: usize,
    seed: u64,
    horizon_row: Option<usize>,
    backdrop: bool,
    featureless: bool,
    ground_level: Option<u8>,
    ground_noise: Option<f64>,
    sky_level: Option<u8>,
    rock_level: Option<u8>,
    rocks: Option<usize>,
    sensor_noise: Option<f64>,
    gain: Option<f64>,
) -> PyResult<PyScene> {
    guard(|| {
        crate::vision::check_output_size(py, width, height)?;
        let mut p = if featureless {
            SceneParams::featureless(width, height)
        } else {
            SceneParams::new(width, height)
        };
        p.seed = seed;
        if let Some(r) = horizon_row {
            p.horizon_row = Some(r);
        }
        if !backdrop {
            p.horizon_row = None;
        }
        if let Some(v) = ground_level {
            p.ground_level = v;
        }
        if let Some(v) = ground_noise {
            p.ground_noise = v;
        }
        if let Some(v) = sky_level {
            p.sky_level = v;
        }
        if let Some(v) = rock_level {
            p.rock_level = v;
        }
        if let Some(v) = rocks {
            p.rocks = v;
        }
        if let Some(v) = sensor_noise {
            p.sensor_noise = v;
        }
        if let Some(v) = gain {
            p.gain = v;
        }
        let inner = py
            .detach(|| Scene::new(p))
            .map_err(|e| terrain_err(py, e))?;
        Ok(PyScene { inner })
    })
}

/// Adds this module's classes and functions to `m`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCamera>()?;
    m.add_class::<PyVerdict>()?;
    m.add_class::<PyDetector>()?;
    m.add_class::<PyFrameReport>()?;
    m.add_class::<PyPipeline>()?;
    m.add_class::<PyScene>()?;
    m.add_function(wrap_pyfunction!(synth_scene, m)?)?;
    Ok(())
}

/// `denoise_temporal` as `DenoiseParams::temporal_frames`: a power of two in `1..=64`, else
/// `ConfigError` naming the keyword.
fn temporal_frames(py: Python<'_>, k: i64) -> PyResult<u32> {
    match u32::try_from(k) {
        Ok(k) if k.is_power_of_two() && k <= MAX_TEMPORAL_FRAMES => Ok(k),
        _ => Err(config_err(
            py,
            format!("denoise_temporal must be 1, 2, 4, 8, 16, 32 or 64 frames, got {k}"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{class_name, with_py};

    #[test]
    fn verdicts_by_hand() {
        with_py(|py| {
            let v = PyVerdict::py_new(py, "stuck", 3.5).unwrap();
            assert_eq!((v.kind(), v.timestamp(), v.reason()), ("stuck", 3.5, None));
            let e = v.evidence_dict(py).unwrap();
            let held: Vec<String> = e
                .get_item("criteria_held")
                .unwrap()
                .unwrap()
                .extract()
                .unwrap();
            assert!(held.is_empty());
            let ground: String = e.get_item("ground").unwrap().unwrap().extract().unwrap();
            assert_eq!(ground, "skipped");
            assert_eq!(
                class_name(py, &PyVerdict::py_new(py, "stopped", 1.0).unwrap_err()),
                "ConfigError"
            );
            assert_eq!(
                class_name(py, &PyVerdict::py_new(py, "moving", f64::NAN).unwrap_err()),
                "ConfigError"
            );
            assert_eq!(v.__repr__(), "Verdict(kind='stuck', timestamp=3.5)");
        });
    }

    #[test]
    fn detector_parameters_are_validated() {
        with_py(|py| {
            // the Python signature's defaults are rover-sim-tuned terrain-core's defaults
            let ok = detector_params(
                py, 5.0, 2.0, 2.0, 2.0, 12.0, 0.5, 10, 16, 2, 0.25, false, 64,
            )
            .unwrap();
            assert_eq!(ok, DetectorParams::default());
            let bad_tau = detector_params(
                py, 0.0, 2.0, 2.0, 2.0, 12.0, 0.5, 10, 16, 0, 0.25, false, 64,
            );
            assert_eq!(class_name(py, &bad_tau.unwrap_err()), "ConfigError");
            let negative = detector_params(
                py, 5.0, 2.0, 2.0, 2.0, 12.0, 0.5, -1, 16, 0, 0.25, false, 64,
            );
            assert_eq!(class_name(py, &negative.unwrap_err()), "ConfigError");
            let bad_alpha = detector_params(
                py, 5.0, -2.0, 2.0, 2.0, 12.0, 0.5, 10, 16, 0, 0.25, false, 64,
            );
            assert_eq!(class_name(py, &bad_alpha.unwrap_err()), "ConfigError");
            let faint =
                detector_params(py, 5.0, 2.0, 2.0, 2.0, 12.0, 0.5, 10, 16, 0, 1.5, false, 64);
            assert_eq!(class_name(py, &faint.unwrap_err()), "ConfigError");
        });
    }

    #[test]
    fn detector_reports_no_reference_then_stuck_on_a_frozen_scene() {
        with_py(|py| {
            let mut det = PyDetector {
                inner: ImmobilityDetector::new(DetectorParams::default()).unwrap(),
            };
            let sig = Py::new(
                py,
                PySignature {
                    inner: terrain_core::ground::GroundSignature {
                        mean: 140.0,
                        std: 5.0,
                        count: 100,
                    },
                },
            )
            .unwrap();
            let first = det.update(py, 0.0, sig.borrow(py), Some(40), None).unwrap();
            assert_eq!(
                (first.kind(), first.reason()),
                ("unknown", Some("no_reference"))
            );
            let mut last = first;
            for i in 1..=60 {
                last = det
                    .update(py, i as f64 * 0.1, sig.borrow(py), Some(40), None)
                    .unwrap();
            }
            assert_eq!(last.kind(), "stuck");
            let back = det
                .update(py, 1.0, sig.borrow(py), Some(40), None)
                .unwrap_err();
            assert_eq!(class_name(py, &back), "ConfigError");
            let neg = det
                .update(py, 7.0, sig.borrow(py), Some(-3), None)
                .unwrap_err();
            assert_eq!(class_name(py, &neg), "ConfigError");
            det.reset();
            assert_eq!(det.stored(), 0);
        });
    }
}
