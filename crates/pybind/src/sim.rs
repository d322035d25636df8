//! The digital twin (rover-sim) from Python: a `SimConfig`, a `ClosedLoop` stepped frame by
//! frame (each step a frozen `SimFrame`), its `SimResult` (timeline columns, events, truly
//! stuck intervals, metrics, the `Detection` snapshot of the first Stuck verdict), `run_sim`,
//! and the thesis's experiment matrix (`run_experiment` and its `ExperimentResult`).
//!
//! A long run keeps a bounded timeline (`SimConfig(keep_frames=...)`), streams every record to
//! a JSON Lines file (`ClosedLoop(config, stream=path)`) and counts everything
//! (`ClosedLoop.counters`, `SimResult.counters`).
//!
//! The GIL is released while the loop runs (one `py.detach` per camera frame, with a check for
//! Ctrl-C between frames in `run_sim` and `ClosedLoop.run`, and one for a whole experiment).
//! Frames and masks go to numpy without a copy of the buffer they are handed in: a step's
//! frame is one copy of the twin's (which renders the next frame into the same buffer), the
//! detection snapshot's frame and mask none.

use crate::errors::{Kind, config_err, guard, hal_err, new_err};
use crate::frame::gray_to_array;
use crate::pipeline::PyVerdict;
use crate::regions::PyRegions;
use crate::vision::{PyHorizon, PySignature, check_output_size};
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rover_hal::gait::BuiltinGait;
use rover_hal::reconfig::Action;
use rover_sim::closed_loop::{ClosedLoop, SimConfig, SimGait, SimRun, leg_map_for};
use rover_sim::course::{BUILTIN, Course};
use rover_sim::experiment::{
    CSV_COLUMNS, ExperimentConfig, TrialRow, run_trial, summary_markdown, to_csv, to_markdown,
};
use rover_sim::metrics::Metrics;
use rover_sim::physics::GroundTruth;
use rover_sim::render::{Lighting, twin_camera};
use rover_sim::stream::JsonLinesSink;
use rover_sim::timeline::{
    Counters, DetectionSnapshot, Event, EventKind, FrameRecord, Retention, verdict_summary,
};
use terrain_core::frame::GrayImage;
use terrain_core::ground::GroundSignature;
use terrain_core::horizon::Horizon;
use terrain_core::regions::Region;

/// Wall time the twin runs with the GIL released between checks for Ctrl-C in `run()` and
/// `run_sim()` without a callback.
const RUN_SLICE: std::time::Duration = std::time::Duration::from_millis(50);

/// Largest camera frame (pixels) a simulation renders: 2048 x 2048. Every frame is rendered
/// and judged, so larger sizes only make a run slow.
pub const MAX_SIM_PIXELS: usize = 2048 * 2048;

/// The Python exception kind of a rover-sim error: bad courses and parameters are
/// `ConfigError`, device failures `DeviceError`, anything else (a frame buffer, the vision
/// pipeline refusing the twin's frame, the timeline stream failing to write) `WheellegError`.
pub fn sim_kind(e: &rover_sim::Error) -> Kind {
    use rover_sim::Error as E;
    match e {
        E::CourseToml { .. } | E::Course { .. } | E::UnknownCourse(_) | E::Param { .. } => {
            Kind::Config
        }
        E::Device(_) => Kind::Device,
        E::Frame(_) | E::Vision(_) | E::Sink(_) => Kind::Wheelleg,
    }
}

/// A rover-sim error as its Python exception, with its message.
pub fn sim_err(py: Python<'_>, e: rover_sim::Error) -> PyErr {
    new_err(py, sim_kind(&e), e.to_string())
}

/// `{time, kind, speed, pose, duration_s, deployments}` of an action carried out at `time`.
fn action_dict<'py>(py: Python<'py>, time: f64, a: &Action) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("time", time)?;
    d.set_item("kind", a.kind_name())?;
    d.set_item(
        "speed",
        match a {
            Action::Drive { speed } => Some(*speed),
            _ => None,
        },
    )?;
    d.set_item("pose", a.pose().map(|(p, _)| p))?;
    d.set_item("duration_s", a.pose().map(|(_, t)| t.as_secs_f64()))?;
    d.set_item(
        "deployments",
        match a {
            Action::GiveUp { deployments } => Some(*deployments),
            _ => None,
        },
    )?;
    Ok(d)
}

/// Ground truth as a dict of plain numbers.
fn truth_dict<'py>(py: Python<'py>, t: &GroundTruth) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("time", t.time)?;
    d.set_item("x", t.x)?;
    d.set_item("y", t.y)?;
    d.set_item("heading", t.heading)?;
    d.set_item("speed", t.speed)?;
    d.set_item("commanded_speed", t.commanded_speed)?;
    d.set_item("wheel_speed", (t.wheel_speed[0], t.wheel_speed[1]))?;
    d.set_item("sinkage", t.sinkage)?;
    d.set_item("zone", t.zone)?;
    d.set_item("legs_deployed", t.legs_deployed)?;
    d.set_item("truly_stuck", t.stuck)?;
    Ok(d)
}

/// A run's metrics as a dict (the keys of `SimResult.metrics`).
fn metrics_dict<'py>(py: Python<'py>, m: &Metrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("start_x_m", m.start_x)?;
    d.set_item("end_x_m", m.end_x)?;
    d.set_item("time_s", m.duration_s)?;
    d.set_item("wheels_stopped", m.wheels_stopped)?;
    d.set_item("legs_deployed", m.legs_deployed)?;
    d.set_item("deployments", m.deployments)?;
    d.set_item("continued_progress", m.continued_progress)?;
    d.set_item("gave_up", m.gave_up)?;
    d.set_item("frames", m.frames)?;
    d.set_item("stuck_intervals", m.stuck_intervals)?;
    d.set_item("truly_stuck_s", m.truly_stuck_s)?;
    d.set_item("detection_latency_mean_s", m.detection_latency_mean_s)?;
    d.set_item("detection_latency_max_s", m.detection_latency_max_s)?;
    d.set_item("false_stuck_verdicts", m.false_stuck_verdicts)?;
    d.set_item("false_deployments", m.false_deployments)?;
    d.set_item("longest_false_stuck_run_s", m.longest_false_stuck_run_s)?;
    d.set_item("missed_stuck", m.missed_stuck)?;
    d.set_item("unknown_verdicts", m.unknown_verdicts)?;
    d.set_item("wheel_odometry_m", m.wheel_odometry_m)?;
    Ok(d)
}

/// A run's counters as a dict (the keys of `ClosedLoop.counters`).
fn counters_dict<'py>(py: Python<'py>, c: &Counters) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("frames", c.frames)?;
    d.set_item("frames_judged", c.frames_judged)?;
    d.set_item("frames_dropped", c.frames_dropped)?;
    d.set_item("frames_overrun", c.frames_overrun)?;
    let v = PyDict::new(py);
    v.set_item("moving", c.verdicts.moving)?;
    v.set_item("stuck", c.verdicts.stuck)?;
    v.set_item("unknown", c.verdicts.unknown)?;
    d.set_item("verdicts", v)?;
    let a = PyDict::new(py);
    let n = &c.actions;
    a.set_item("drive", n.drive)?;
    a.set_item("stop_wheels", n.stop_wheels)?;
    a.set_item("deploy_legs", n.deploy_legs)?;
    a.set_item("gait_step", n.gait_step)?;
    a.set_item("retract_legs", n.retract_legs)?;
    a.set_item("reset_detector", n.reset_detector)?;
    a.set_item("give_up", n.give_up)?;
    d.set_item("actions", a)?;
    d.set_item("transitions", c.transitions)?;
    d.set_item("events", c.events)?;
    d.set_item("deployments", c.deployments)?;
    d.set_item("stuck_intervals", c.stuck_intervals)?;
    Ok(d)
}

/// An event as a dict: `time`, `kind` and `text` (the event in words) always; `from`, `to`,
/// `cause` for transitions; `x` for the first truly stuck moment and the first Stuck verdict;
/// `deployments` for giving up; `reason` for the end.
fn event_dict<'py>(py: Python<'py>, e: &Event) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("time", e.time)?;
    let kind = match e.kind {
        EventKind::Transition(t) => {
            d.set_item("from", t.from.name())?;
            d.set_item("to", t.to.name())?;
            d.set_item("cause", t.cause.to_string())?;
            "transition"
        }
        EventKind::FirstTrulyStuck { x } => {
            d.set_item("x", x)?;
            "first_truly_stuck"
        }
        EventKind::FirstStuckVerdict { x } => {
            d.set_item("x", x)?;
            "first_stuck_verdict"
        }
        EventKind::DetectorReset => "detector_reset",
        EventKind::GaveUp { deployments } => {
            d.set_item("deployments", deployments)?;
            "gave_up"
        }
        EventKind::Ended(r) => {
            d.set_item("reason", r.to_string())?;
            "ended"
        }
    };
    d.set_item("kind", kind)?;
    d.set_item("text", e.to_string())?;
    Ok(d)
}

/// A read-only view of `arr` (the object it belongs to is frozen).
fn read_only<'py, T: numpy::Element>(
    arr: Bound<'py, PyArray2<T>>,
) -> PyResult<Bound<'py, PyArray2<T>>> {
    let kwargs = PyDict::new(arr.py());
    kwargs.set_item("write", false)?;
    arr.call_method("setflags", (), Some(&kwargs))?;
    Ok(arr)
}

/// A grey image as a read-only numpy array that owns its buffer (no copy).
fn frozen_gray<'py>(py: Python<'py>, img: GrayImage) -> PyResult<Bound<'py, PyArray2<u8>>> {
    read_only(gray_to_array(py, img)?)
}

/// `value` (the argument `name`) as a whole number in `min..=max`, else `ConfigError`.
fn whole<T: TryFrom<i128>>(
    py: Python<'_>,
    name: &str,
    value: i128,
    min: i128,
    max: T,
) -> PyResult<T>
where
    i128: From<T>,
{
    let max = i128::from(max);
    if value < min || value > max {
        return Err(config_err(
            py,
            format!("{name} must be a whole number in [{min}, {max}], got {value}"),
        ));
    }
    T::try_from(value).map_err(|_| config_err(py, format!("{name} = {value} is out of range")))
}

/// The lighting preset for a Python value: 5, 50 or 100 (percent, also as text such as `"50"`
/// or `"50%"`) or a name (`"glowstick"`, `"lamp"`, `"fluorescent"`). Returns the preset and
/// its percent.
fn lighting_from(py: Python<'_>, value: &Bound<'_, PyAny>) -> PyResult<(Lighting, u32)> {
    let bad = |what: String| {
        config_err(
            py,
            format!(
                "lighting must be 5, 50 or 100 (percent) or one of \"glowstick\", \"lamp\", \
                 \"fluorescent\", got {what}"
            ),
        )
    };
    let percent = if value.is_instance_of::<pyo3::types::PyBool>() {
        return Err(bad(value.repr().map(|r| r.to_string()).unwrap_or_default()));
    } else if let Ok(p) = value.extract::<i64>() {
        p
    } else if let Ok(text) = value.extract::<String>() {
        let t = text.trim().to_ascii_lowercase();
        match t.as_str() {
            "glowstick" => 5,
            "lamp" => 50,
            "fluorescent" => 100,
            other => other
                .trim_end_matches('%')
                .trim()
                .parse::<i64>()
                .map_err(|_| bad(format!("{text:?}")))?,
        }
    } else {
        return Err(bad(value.repr().map(|r| r.to_string()).unwrap_or_default()));
    };
    let p = u32::try_from(percent).map_err(|_| bad(percent.to_string()))?;
    let lighting = Lighting::thesis_percent(p).map_err(|_| bad(percent.to_string()))?;
    Ok((lighting, p))
}

/// The gait for a Python value: a built-in name or a `Gait`.
fn gait_from(py: Python<'_>, value: &Bound<'_, PyAny>) -> PyResult<SimGait> {
    if let Ok(g) = value.cast::<crate::control::PyGait>() {
        return Ok(SimGait::Custom(g.get().inner.clone()));
    }
    let name: String = value.extract().map_err(|_| {
        config_err(
            py,
            "gait must be a built-in gait's name (\"six-leg\", \"four-leg\", \"ripple\") or a Gait",
        )
    })?;
    let g = BuiltinGait::from_name(&name).ok_or_else(|| {
        let names: Vec<&str> = BuiltinGait::ALL.iter().map(|g| g.name()).collect();
        config_err(
            py,
            format!("no built-in gait {name:?}: the built-in gaits are {names:?}"),
        )
    })?;
    Ok(SimGait::Builtin(g))
}

/// Everything a closed-loop run of the twin needs: the course, the gait, the light, the camera
/// and the time limit. The defaults are the demo's: solid ground then a sand dune, the four-leg
/// gait, 100 % light, a 200x150 camera at 10 fps, at most 240 simulated seconds. Checked when
/// made: a bad value raises `ConfigError` saying which and why.
///
/// - `course`: a built-in course's name (`SimConfig.builtin_courses()`); `course_toml`: the
///   text of a course TOML file instead.
/// - `gait`: a built-in gait's name or a `Gait` (None: four-leg); `lighting`: 5, 50 or 100
///   (percent) or `"glowstick"`, `"lamp"`, `"fluorescent"` (None: 100); `featureless`: ground
///   without texture, rocks or backdrop (the thesis's Antarctica case); `seed`: the rocks and
///   the sensor noise.
/// - `width`, `height`, `fps`: the camera's frame size (pixels) and rate; `duration_s`: the
///   longest run (simulated seconds); `stop_past_barriers_m`: end once this far past the last
///   dune or obstacle (default 0.3; None: run to the time limit); `physics_dt`: the physics
///   step (seconds).
/// - `confirm_stuck_s`: how long Stuck verdicts must hold before the legs deploy (None:
///   rover-sim's default; 0 is the thesis).
/// - `keep_frames`: how many frame records the run keeps in memory (None: all of them, for the
///   plots; 0: none, e.g. when streaming), and with a bound, `keep_changes`: how many frames at
///   which something changed, events and truly stuck intervals it keeps.
/// - `frame_loss`: the fraction of camera frames the camera loses, in [0, 1) (counted as
///   dropped).
#[pyclass(frozen, module = "wheelleg._native", name = "SimConfig")]
#[derive(Debug, Clone)]
pub struct PySimConfig {
    /// The Rust value.
    pub inner: SimConfig,
    lighting_percent: u32,
}

#[pymethods]
impl PySimConfig {
    /// A configuration (its parameters are described in the class's doc comment: pyo3 drops
    /// this one).
    #[new]
    #[pyo3(signature = (
        course = "solid-then-dune", *, course_toml = None, gait = None, lighting = None,
        featureless = false, seed = 1, width = 200, height = 150, fps = 10.0,
        duration_s = 240.0, stop_past_barriers_m = Some(0.3), physics_dt = 0.01,
        confirm_stuck_s = None, keep_frames = None, keep_changes = 100, frame_loss = 0.0
    ))]
    #[allow(clippy::too_many_arguments)]
    fn py_new(
        py: Python<'_>,
        course: &str,
        course_toml: Option<&str>,
        gait: Option<&Bound<'_, PyAny>>,
        lighting: Option<&Bound<'_, PyAny>>,
        featureless: bool,
        seed: i128,
        width: i128,
        height: i128,
        fps: f64,
        duration_s: f64,
        stop_past_barriers_m: Option<f64>,
        physics_dt: f64,
        confirm_stuck_s: Option<f64>,
        keep_frames: Option<i128>,
        keep_changes: i128,
        frame_loss: f64,
    ) -> PyResult<Self> {
        guard(|| {
            let seed = whole(py, "seed", seed, 0, u64::MAX)?;
            let width = whole(py, "width", width, 1, u32::MAX)? as usize;
            let height = whole(py, "height", height, 1, u32::MAX)? as usize;
            let course = match course_toml {
                Some(text) => Course::from_toml(text),
                None => Course::builtin(course),
            }
            .map_err(|e| sim_err(py, e))?;
            let mut inner = SimConfig::new(course);
            if let Some(g) = gait {
                inner.gait = gait_from(py, g)?;
            }
            let (light, percent) = match lighting {
                Some(l) => lighting_from(py, l)?,
                None => (Lighting::fluorescent(), 100),
            };
            inner.lighting = light;
            inner.featureless = featureless;
            inner.seed = seed;
            check_output_size(py, width, height)?;
            if width.saturating_mul(height) > MAX_SIM_PIXELS {
                return Err(config_err(
                    py,
                    format!(
                        "a {width}x{height} camera is larger than the {MAX_SIM_PIXELS} pixels a \
                         simulation renders (the thesis's is 200x150)"
                    ),
                ));
            }
            inner.width = width;
            inner.height = height;
            inner.fps = fps;
            inner.duration_s = duration_s;
            inner.stop_past_barriers_m = stop_past_barriers_m;
            inner.physics_dt = physics_dt;
            if let Some(c) = confirm_stuck_s {
                inner.confirm_stuck_s = c;
            }
            let max = Retention::MAX as u64;
            inner.retention = match keep_frames {
                None => Retention::All,
                Some(0) => Retention::None,
                Some(n) => Retention::Recent {
                    frames: whole(py, "keep_frames", n, 0, max)? as usize,
                    changes: whole(py, "keep_changes", keep_changes, 1, max)? as usize,
                },
            };
            inner.frame_loss = frame_loss;
            inner.validate().map_err(|e| sim_err(py, e))?;
            twin_camera(width, height).map_err(|e| sim_err(py, e))?;
            // What `ClosedLoop` would refuse later, refused now as a configuration error.
            let g = inner
                .gait
                .load()
                .map_err(|e| config_err(py, e.to_string()))?;
            g.validate(&inner.servo_limits)
                .map_err(|e| hal_err(py, e))?;
            leg_map_for(&g, &inner.servo_limits).map_err(|e| config_err(py, e.to_string()))?;
            Ok(PySimConfig {
                inner,
                lighting_percent: percent,
            })
        })
    }

    /// The names of the built-in courses (the thesis's three set-ups).
    #[staticmethod]
    fn builtin_courses() -> Vec<&'static str> {
        BUILTIN.iter().map(|(name, _)| *name).collect()
    }

    /// The course's name.
    #[getter]
    fn course(&self) -> &str {
        &self.inner.course.name
    }

    /// The course's description.
    #[getter]
    fn course_description(&self) -> &str {
        &self.inner.course.description
    }

    /// Where the rover starts (m).
    #[getter]
    fn start_x(&self) -> f64 {
        self.inner.course.start_x
    }

    /// Where the course ends (m).
    #[getter]
    fn end_x(&self) -> f64 {
        self.inner.course.end_x()
    }

    /// The course's zones, in order: dicts `{kind, start, end, stalls_wheels}` (metres;
    /// `kind` one of `"tile"`, `"solid"`, `"loose_sand"`, `"dune"`, `"obstacle"`).
    #[getter]
    fn zones<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let items: PyResult<Vec<_>> = self
            .inner
            .course
            .zones()
            .iter()
            .map(|z| {
                let d = PyDict::new(py);
                d.set_item("kind", z.kind.name())?;
                d.set_item("start", z.start)?;
                d.set_item("end", z.end)?;
                d.set_item("stalls_wheels", z.kind.stalls_wheels())?;
                Ok(d)
            })
            .collect();
        PyList::new(py, items?)
    }

    /// The gait's name.
    #[getter]
    fn gait(&self) -> String {
        self.inner.gait.name()
    }

    /// The light, percent of the thesis's brightest (5, 50 or 100).
    #[getter]
    fn lighting_percent(&self) -> u32 {
        self.lighting_percent
    }

    /// Whether the terrain is featureless.
    #[getter]
    fn featureless(&self) -> bool {
        self.inner.featureless
    }

    /// The seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// Camera frame width (pixels).
    #[getter]
    fn width(&self) -> usize {
        self.inner.width
    }

    /// Camera frame height (pixels).
    #[getter]
    fn height(&self) -> usize {
        self.inner.height
    }

    /// Camera frames per second.
    #[getter]
    fn fps(&self) -> f64 {
        self.inner.fps
    }

    /// The longest run (simulated seconds).
    #[getter]
    fn duration_s(&self) -> f64 {
        self.inner.duration_s
    }

    /// End once this far (m) past the last dune or obstacle, or None.
    #[getter]
    fn stop_past_barriers_m(&self) -> Option<f64> {
        self.inner.stop_past_barriers_m
    }

    /// The physics step (s).
    #[getter]
    fn physics_dt(&self) -> f64 {
        self.inner.physics_dt
    }

    /// Seconds Stuck verdicts must hold before the legs deploy.
    #[getter]
    fn confirm_stuck_s(&self) -> f64 {
        self.inner.confirm_stuck_s
    }

    /// Frame records the run keeps in memory: None for all of them, 0 for none.
    #[getter]
    fn keep_frames(&self) -> Option<usize> {
        self.inner.retention.frame_bound()
    }

    /// With a bound on the frames kept: how many changed frames, events and truly stuck
    /// intervals are kept (None when everything is kept).
    #[getter]
    fn keep_changes(&self) -> Option<usize> {
        self.inner.retention.change_bound()
    }

    /// The fraction of camera frames the camera loses.
    #[getter]
    fn frame_loss(&self) -> f64 {
        self.inner.frame_loss
    }

    /// The detector's `tau` (s): how far back the reference frame is.
    #[getter]
    fn tau(&self) -> f64 {
        self.inner.vision.detector.tau
    }

    fn __repr__(&self) -> String {
        let c = &self.inner;
        format!(
            "SimConfig(course='{}', gait='{}', lighting={}, featureless={}, seed={}, \
             width={}, height={}, fps={:?}, duration_s={:?})",
            c.course.name,
            c.gait.name(),
            self.lighting_percent,
            if c.featureless { "True" } else { "False" },
            c.seed,
            c.width,
            c.height,
            c.fps,
            c.duration_s
        )
    }
}

/// One camera frame of a closed-loop run: its time, the controller's mode, the detector's
/// verdict, the ground truth, the deployments so far and the actions carried out since the
/// previous frame; from `ClosedLoop.step` also what the pipeline found (horizon, regions) and,
/// when asked, the camera frame itself.
#[pyclass(frozen, module = "wheelleg._native", name = "SimFrame")]
pub struct PySimFrame {
    record: FrameRecord,
    verdict: Py<PyVerdict>,
    horizon: Option<Py<PyHorizon>>,
    regions: Option<Py<PyRegions>>,
    signature: Option<Py<PySignature>>,
    image: Option<Py<PyArray2<u8>>>,
}

/// What the pipeline found in a step's frame (signature, horizon, regions), for a `SimFrame`.
type Found = (GroundSignature, Option<Horizon>, Vec<Region>);

/// One step of the loop: its record, what the pipeline found, the image when asked for.
type Stepped = (FrameRecord, Option<Found>, Option<GrayImage>);

impl PySimFrame {
    /// A frame of a record, with what the pipeline found and the image when known.
    fn new(
        py: Python<'_>,
        record: FrameRecord,
        found: Option<Found>,
        image: Option<GrayImage>,
    ) -> PyResult<Self> {
        let verdict = Py::new(
            py,
            PyVerdict {
                inner: record.verdict,
            },
        )?;
        let (signature, horizon, regions) = match found {
            Some((s, h, r)) => (
                Some(Py::new(py, PySignature { inner: s })?),
                h.map(|h| Py::new(py, PyHorizon { inner: h })).transpose()?,
                Some(Py::new(py, PyRegions::new(r))?),
            ),
            None => (None, None, None),
        };
        let image = image
            .map(|img| frozen_gray(py, img).map(Bound::unbind))
            .transpose()?;
        Ok(PySimFrame {
            record,
            verdict,
            horizon,
            regions,
            signature,
            image,
        })
    }
}

#[pymethods]
impl PySimFrame {
    /// Simulated time of the frame (s).
    #[getter]
    fn time(&self) -> f64 {
        self.record.time
    }

    /// The controller's mode after it judged the frame (as `ReconfigController.mode`).
    #[getter]
    fn mode(&self) -> &'static str {
        self.record.mode.name()
    }

    /// The detector's verdict on the frame, with its evidence.
    #[getter]
    fn verdict(&self, py: Python<'_>) -> Py<PyVerdict> {
        self.verdict.clone_ref(py)
    }

    /// The verdict in a few words, e.g. `Moving (ground +3.1)` or `Stuck (3/3 landmarks)`.
    #[getter]
    fn verdict_summary(&self) -> String {
        verdict_summary(&self.record.verdict)
    }

    /// True forward position (m).
    #[getter]
    fn x(&self) -> f64 {
        self.record.truth.x
    }

    /// True speed over the ground (m/s).
    #[getter]
    fn speed(&self) -> f64 {
        self.record.truth.speed
    }

    /// Whether the rover is truly stuck (commanded to move on its wheels but not moving).
    #[getter]
    fn truly_stuck(&self) -> bool {
        self.record.truth.stuck
    }

    /// Whether the legs are deployed.
    #[getter]
    fn legs_deployed(&self) -> bool {
        self.record.truth.legs_deployed
    }

    /// Leg deployments so far.
    #[getter]
    fn deployments(&self) -> u32 {
        self.record.deployments
    }

    /// All of the ground truth: a dict `{time, x, y, heading, speed, commanded_speed,
    /// wheel_speed, sinkage, zone, legs_deployed, truly_stuck}`.
    #[getter]
    fn truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        truth_dict(py, &self.record.truth)
    }

    /// The actions carried out since the previous frame: dicts `{time, kind, speed, pose,
    /// duration_s, deployments}`.
    #[getter]
    fn actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let items: PyResult<Vec<_>> = self
            .record
            .actions
            .iter()
            .map(|(t, a)| action_dict(py, *t, a))
            .collect();
        PyList::new(py, items?)
    }

    /// The ground signature of the frame (None for the frames of a `SimResult`).
    #[getter]
    fn signature(&self, py: Python<'_>) -> Option<Py<PySignature>> {
        self.signature.as_ref().map(|s| s.clone_ref(py))
    }

    /// The horizon found in the frame (None when none was found, and for the frames of a
    /// `SimResult`).
    #[getter]
    fn horizon(&self, py: Python<'_>) -> Option<Py<PyHorizon>> {
        self.horizon.as_ref().map(|h| h.clone_ref(py))
    }

    /// The landmark regions of the frame (None for the frames of a `SimResult`).
    #[getter]
    fn regions(&self, py: Python<'_>) -> Option<Py<PyRegions>> {
        self.regions.as_ref().map(|r| r.clone_ref(py))
    }

    /// The grey camera frame, read-only `(height, width)` `uint8`, when the step was asked for
    /// it (`ClosedLoop.step(with_frame=True)`), else None.
    #[getter]
    fn frame<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<u8>>> {
        self.image.as_ref().map(|a| a.bind(py).clone())
    }

    /// `{time, mode, verdict, verdict_summary, x, speed, truly_stuck, legs_deployed,
    /// deployments}` (JSON-ready).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("time", self.record.time)?;
        d.set_item("mode", self.mode())?;
        d.set_item("verdict", self.record.verdict.kind.name())?;
        d.set_item("verdict_summary", self.verdict_summary())?;
        d.set_item("x", self.record.truth.x)?;
        d.set_item("speed", self.record.truth.speed)?;
        d.set_item("truly_stuck", self.record.truth.stuck)?;
        d.set_item("legs_deployed", self.record.truth.legs_deployed)?;
        d.set_item("deployments", self.record.deployments)?;
        Ok(d)
    }

    /// One line: time, mode, verdict, position, speed, deployments (and "truly stuck").
    fn __str__(&self) -> String {
        self.record.to_string()
    }

    fn __repr__(&self) -> String {
        format!(
            "SimFrame(time={:.2}, mode='{}', verdict='{}', x={:.3}, deployments={})",
            self.record.time,
            self.mode(),
            self.record.verdict.kind.name(),
            self.record.truth.x,
            self.record.deployments
        )
    }
}

/// The camera frame of the first Stuck verdict and what the pipeline found in it: enough for
/// the four-panel figure.
#[pyclass(frozen, module = "wheelleg._native", name = "Detection")]
pub struct PyDetection {
    time: f64,
    truth: GroundTruth,
    frame: Py<PyArray2<u8>>,
    landmark_mask: Py<PyArray2<u8>>,
    signature: Py<PySignature>,
    horizon: Option<Py<PyHorizon>>,
    regions: Py<PyRegions>,
    verdict: Py<PyVerdict>,
}

impl PyDetection {
    /// The Python view of a snapshot; its images become numpy arrays without a copy.
    fn new(py: Python<'_>, d: DetectionSnapshot) -> PyResult<Self> {
        Ok(PyDetection {
            time: d.time,
            truth: d.truth,
            frame: frozen_gray(py, d.frame)?.unbind(),
            landmark_mask: frozen_gray(py, d.landmark_mask)?.unbind(),
            signature: Py::new(py, PySignature { inner: d.signature })?,
            horizon: d
                .horizon
                .map(|h| Py::new(py, PyHorizon { inner: h }))
                .transpose()?,
            regions: Py::new(py, PyRegions::new(d.regions))?,
            verdict: Py::new(py, PyVerdict { inner: d.verdict })?,
        })
    }
}

#[pymethods]
impl PyDetection {
    /// Simulated time of the frame (s).
    #[getter]
    fn time(&self) -> f64 {
        self.time
    }

    /// True position at that time (m).
    #[getter]
    fn x(&self) -> f64 {
        self.truth.x
    }

    /// All of the ground truth at that time (the keys of `SimFrame.truth`).
    #[getter]
    fn truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        truth_dict(py, &self.truth)
    }

    /// The grey camera frame, read-only `(height, width)` `uint8`.
    #[getter]
    fn frame<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<u8>> {
        self.frame.bind(py).clone()
    }

    /// The landmark mask (255 landmark, 0 not), read-only `(height, width)` `uint8`.
    #[getter]
    fn landmark_mask<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<u8>> {
        self.landmark_mask.bind(py).clone()
    }

    /// The ground signature.
    #[getter]
    fn signature(&self, py: Python<'_>) -> Py<PySignature> {
        self.signature.clone_ref(py)
    }

    /// The horizon, or None.
    #[getter]
    fn horizon(&self, py: Python<'_>) -> Option<Py<PyHorizon>> {
        self.horizon.as_ref().map(|h| h.clone_ref(py))
    }

    /// The landmark regions.
    #[getter]
    fn regions(&self, py: Python<'_>) -> Py<PyRegions> {
        self.regions.clone_ref(py)
    }

    /// The verdict (Stuck) and its evidence.
    #[getter]
    fn verdict(&self, py: Python<'_>) -> Py<PyVerdict> {
        self.verdict.clone_ref(py)
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Detection(time={:.2}, x={:.3}, horizon={}, regions={})",
            self.time,
            self.truth.x,
            self.horizon
                .as_ref()
                .map(|h| h.get().inner.row.to_string())
                .unwrap_or_else(|| "None".into()),
            self.regions.bind(py).get().items().len()
        )
    }
}

/// What a finished run gives back: the timeline (one record per camera frame), the events,
/// the truly stuck intervals, the metrics and the detection snapshot.
#[pyclass(frozen, module = "wheelleg._native", name = "SimResult")]
pub struct PySimResult {
    run: SimRun,
    detection: Option<Py<PyDetection>>,
    wall_time_s: f64,
}

impl PySimResult {
    /// The Python view of a run; the detection snapshot moves into numpy arrays.
    fn new(py: Python<'_>, mut run: SimRun, wall_time_s: f64) -> PyResult<Self> {
        let detection = run
            .timeline
            .detection
            .take()
            .map(|d| Py::new(py, PyDetection::new(py, d)?))
            .transpose()?;
        Ok(PySimResult {
            run,
            detection,
            wall_time_s,
        })
    }

    fn frames_of<'a>(
        &self,
        py: Python<'_>,
        records: impl Iterator<Item = &'a FrameRecord>,
    ) -> PyResult<Vec<PySimFrame>> {
        records
            .map(|r| PySimFrame::new(py, r.clone(), None, None))
            .collect()
    }
}

#[pymethods]
impl PySimResult {
    /// The course's name.
    #[getter]
    fn course(&self) -> &str {
        &self.run.course
    }

    /// The gait's name.
    #[getter]
    fn gait(&self) -> &str {
        &self.run.gait
    }

    /// The seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.run.seed
    }

    /// Why the run ended: `"time limit"`, `"gave up"`, `"past the last barrier"` or `"end of
    /// the course"`.
    #[getter]
    fn end_reason(&self) -> String {
        self.run.end.to_string()
    }

    /// Real time the run took (s): pseudo-terminal round trips, rendering, vision.
    #[getter]
    fn wall_time_s(&self) -> f64 {
        self.wall_time_s
    }

    /// The results, a dict: `start_x_m`, `end_x_m`, `time_s`, `wheels_stopped`,
    /// `legs_deployed`, `deployments`, `continued_progress`, `gave_up` (the thesis's columns),
    /// `frames`, `stuck_intervals`, `truly_stuck_s`, `detection_latency_mean_s` and
    /// `detection_latency_max_s` (None when nothing was detected), `false_stuck_verdicts`,
    /// `false_deployments`, `missed_stuck`, `unknown_verdicts`, `wheel_odometry_m`.
    #[getter]
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        metrics_dict(py, &self.run.metrics)
    }

    /// What the run counted, whatever it kept: a dict `frames` (delivered by the camera),
    /// `frames_judged`, `frames_dropped` (lost by the camera, not judged), `frames_overrun`
    /// (more real time than the frame period), `verdicts` (`moving`, `stuck`, `unknown`),
    /// `actions` by kind (`drive`, `stop_wheels`, `deploy_legs`, `gait_step`,
    /// `retract_legs`, `reset_detector`, `give_up`), `transitions`, `events`, `deployments`,
    /// `stuck_intervals`.
    #[getter]
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        counters_dict(py, &self.run.counters)
    }

    /// The metrics in words (a few lines).
    fn summary(&self) -> String {
        self.run.metrics.to_string()
    }

    /// The timeline as columns, one entry per camera frame: numpy arrays `time`, `x`, `y`,
    /// `speed`, `commanded_speed`, `sinkage` (`float64`), `truly_stuck`, `legs_deployed`
    /// (`bool`), `deployments` (`uint32`), and lists of str `mode` and `verdict`.
    #[getter]
    fn timeline<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let frames = &self.run.timeline.frames;
        let col = |f: &dyn Fn(&FrameRecord) -> f64| -> Vec<f64> { frames.iter().map(f).collect() };
        let d = PyDict::new(py);
        d.set_item("time", numpy::PyArray1::from_vec(py, col(&|r| r.time)))?;
        d.set_item("x", numpy::PyArray1::from_vec(py, col(&|r| r.truth.x)))?;
        d.set_item("y", numpy::PyArray1::from_vec(py, col(&|r| r.truth.y)))?;
        d.set_item(
            "speed",
            numpy::PyArray1::from_vec(py, col(&|r| r.truth.speed)),
        )?;
        d.set_item(
            "commanded_speed",
            numpy::PyArray1::from_vec(py, col(&|r| r.truth.commanded_speed)),
        )?;
        d.set_item(
            "sinkage",
            numpy::PyArray1::from_vec(py, col(&|r| r.truth.sinkage)),
        )?;
        let flags =
            |f: &dyn Fn(&FrameRecord) -> bool| -> Vec<bool> { frames.iter().map(f).collect() };
        d.set_item(
            "truly_stuck",
            numpy::PyArray1::from_vec(py, flags(&|r| r.truth.stuck)),
        )?;
        d.set_item(
            "legs_deployed",
            numpy::PyArray1::from_vec(py, flags(&|r| r.truth.legs_deployed)),
        )?;
        let deployments: Vec<u32> = frames.iter().map(|r| r.deployments).collect();
        d.set_item("deployments", numpy::PyArray1::from_vec(py, deployments))?;
        let modes: Vec<&str> = frames.iter().map(|r| r.mode.name()).collect();
        d.set_item("mode", PyList::new(py, modes)?)?;
        let kinds: Vec<&str> = frames.iter().map(|r| r.verdict.kind.name()).collect();
        d.set_item("verdict", PyList::new(py, kinds)?)?;
        Ok(d)
    }

    /// Every camera frame, as `SimFrame`s (without images).
    #[getter]
    fn frames(&self, py: Python<'_>) -> PyResult<Vec<PySimFrame>> {
        self.frames_of(py, self.run.timeline.frames.iter())
    }

    /// The frames at which the mode, the verdict's kind or the number of deployments changed
    /// (the first frame included): the short timeline to print.
    fn changes(&self, py: Python<'_>) -> PyResult<Vec<PySimFrame>> {
        self.frames_of(py, self.run.timeline.changes())
    }

    /// The events in time order (see `SimResult` for their keys): dicts with `time`, `kind`
    /// (`"transition"`, `"first_truly_stuck"`, `"first_stuck_verdict"`, `"detector_reset"`,
    /// `"gave_up"`, `"ended"`) and `text`, plus `from`/`to`/`cause`, `x`, `deployments` or
    /// `reason`.
    #[getter]
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let items: PyResult<Vec<_>> = self
            .run
            .timeline
            .events
            .iter()
            .map(|e| event_dict(py, e))
            .collect();
        PyList::new(py, items?)
    }

    /// The intervals in which the rover was truly stuck: dicts `{start, end, detected_at,
    /// latency}` (seconds; `end` None if the run ended in it, `detected_at` and `latency` None
    /// when the detector never said Stuck within it).
    #[getter]
    fn stuck_intervals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let items: PyResult<Vec<_>> = self
            .run
            .timeline
            .stuck_intervals
            .iter()
            .map(|iv| {
                let d = PyDict::new(py);
                d.set_item("start", iv.start)?;
                d.set_item("end", iv.end)?;
                d.set_item("detected_at", iv.detected_at)?;
                d.set_item("latency", iv.latency())?;
                Ok(d)
            })
            .collect();
        PyList::new(py, items?)
    }

    /// The frame of the first Stuck verdict and what the pipeline found in it, or None.
    #[getter]
    fn detection(&self, py: Python<'_>) -> Option<Py<PyDetection>> {
        self.detection.as_ref().map(|d| d.clone_ref(py))
    }

    /// Number of camera frames.
    fn __len__(&self) -> usize {
        self.run.timeline.frames.len()
    }

    fn __repr__(&self) -> String {
        let m = &self.run.metrics;
        format!(
            "SimResult(course='{}', gait='{}', seed={}, frames={}, end_x={:.3}, \
             deployments={}, end_reason='{}')",
            self.run.course,
            self.run.gait,
            self.run.seed,
            self.run.timeline.frames.len(),
            m.end_x,
            m.deployments,
            self.run.end
        )
    }
}

/// The closed loop of the twin: camera, vision, verdict, reconfiguration, the real rover-hal
/// drivers over pseudo-terminals to the device emulators, physics, and back to the camera, on
/// simulated time. `step()` advances one camera frame; `run()` goes to the end; `finish()`
/// ends it and gives the `SimResult`. A context manager: leaving it closes the emulators.
///
/// Built and started from `config` (default: `SimConfig()`, the demo): emulators on
/// pseudo-terminals, the drivers opened on them, the twin, the pipeline and the controller; the
/// first frame is judged. With `stream` (a path), every frame record, dropped frame, event and
/// truly stuck interval is written to that file as JSON Lines as the run goes, and the counters
/// and metrics at the end (rover-sim's `stream` module describes the lines). Raises
/// `DeviceError` if a device cannot be opened, `OSError` if the file cannot be created.
///
/// Not shareable between threads while in use: give each thread its own.
#[pyclass(module = "wheelleg._native", name = "ClosedLoop")]
pub struct PyClosedLoop {
    inner: Option<ClosedLoop>,
}

/// The latest frame's record, what the pipeline found in it and (when asked) its image.
fn latest_of(cl: &ClosedLoop, with_frame: bool) -> Option<Stepped> {
    let record = cl.latest()?.clone();
    let found = cl
        .pipeline()
        .report()
        .map(|r| (r.signature, r.horizon, r.regions.clone()));
    let image = with_frame.then(|| cl.twin().frame().clone());
    Some((record, found, image))
}

impl PyClosedLoop {
    /// The loop, or a `WheellegError` once it has been finished or closed.
    fn live(&mut self, py: Python<'_>) -> PyResult<&mut ClosedLoop> {
        self.inner.as_mut().ok_or_else(|| {
            new_err(
                py,
                Kind::Wheelleg,
                "this ClosedLoop has been finished or closed: make a new one",
            )
        })
    }

    /// The loop, read-only.
    fn peek(&self, py: Python<'_>) -> PyResult<&ClosedLoop> {
        self.inner.as_ref().ok_or_else(|| {
            new_err(
                py,
                Kind::Wheelleg,
                "this ClosedLoop has been finished or closed: make a new one",
            )
        })
    }

    /// Steps frames to the end (GIL released per frame, Ctrl-C checked between frames),
    /// calling `on_frame` with each when given, then finishes.
    fn run_to_end(
        &mut self,
        py: Python<'_>,
        on_frame: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PySimResult> {
        match on_frame {
            Some(cb) => loop {
                py.check_signals()?;
                match self.step_once(py, false)? {
                    Some(frame) => {
                        cb.call1((frame,))?;
                    }
                    None => break,
                }
            },
            // Without a callback, frames are stepped in slices of wall time with the GIL
            // released: reacquiring it once per frame would wait for every other busy Python
            // thread's switch interval.
            None => loop {
                py.check_signals()?;
                let cl = self.live(py)?;
                let more = py
                    .detach(|| -> rover_sim::Result<bool> {
                        let start = std::time::Instant::now();
                        while start.elapsed() < RUN_SLICE {
                            if cl.step_frame()?.is_none() {
                                return Ok(false);
                            }
                        }
                        Ok(true)
                    })
                    .map_err(|e| sim_err(py, e))?;
                if !more {
                    break;
                }
            },
        }
        self.finish_now(py)
    }

    /// One step as a `SimFrame`, or None at the end.
    fn step_once(&mut self, py: Python<'_>, with_frame: bool) -> PyResult<Option<PySimFrame>> {
        let cl = self.live(py)?;
        let stepped = py.detach(|| -> rover_sim::Result<Option<Stepped>> {
            if cl.step_frame()?.is_none() {
                return Ok(None);
            }
            Ok(latest_of(cl, with_frame))
        });
        match stepped.map_err(|e| sim_err(py, e))? {
            Some((record, found, image)) => Ok(Some(PySimFrame::new(py, record, found, image)?)),
            None => Ok(None),
        }
    }

    /// Finishes the run and gives its result.
    fn finish_now(&mut self, py: Python<'_>) -> PyResult<PySimResult> {
        let cl = self.inner.take().ok_or_else(|| {
            new_err(
                py,
                Kind::Wheelleg,
                "this ClosedLoop has been finished or closed: make a new one",
            )
        })?;
        let wall = cl.wall_time().as_secs_f64();
        let run = py.detach(|| cl.finish()).map_err(|e| sim_err(py, e))?;
        PySimResult::new(py, run, wall)
    }
}

#[pymethods]
impl PyClosedLoop {
    /// Builds and starts the loop (its parameters are described in the class's doc comment:
    /// pyo3 drops this one).
    #[new]
    #[pyo3(signature = (config = None, *, stream = None))]
    fn py_new(
        py: Python<'_>,
        config: Option<PyRef<'_, PySimConfig>>,
        stream: Option<std::path::PathBuf>,
    ) -> PyResult<Self> {
        guard(|| {
            let c = match config {
                Some(c) => c.inner.clone(),
                None => SimConfig::demo().map_err(|e| sim_err(py, e))?,
            };
            let sink = match stream {
                Some(path) => {
                    let file = std::fs::File::create(&path).map_err(|e| {
                        pyo3::exceptions::PyOSError::new_err(format!(
                            "cannot create the stream {}: {e}",
                            path.display()
                        ))
                    })?;
                    Some(JsonLinesSink::new(std::io::BufWriter::new(file)))
                }
                None => None,
            };
            let inner = py
                .detach(|| match sink {
                    Some(sink) => ClosedLoop::with_sink(c, sink),
                    None => ClosedLoop::new(c),
                })
                .map_err(|e| sim_err(py, e))?;
            Ok(PyClosedLoop { inner: Some(inner) })
        })
    }

    /// Advances to the next camera frame and judges it; returns its `SimFrame` (with the grey
    /// frame when `with_frame`), or None once the run has ended.
    #[pyo3(signature = (with_frame = false))]
    fn step(&mut self, py: Python<'_>, with_frame: bool) -> PyResult<Option<PySimFrame>> {
        guard(|| self.step_once(py, with_frame))
    }

    /// The latest judged frame (the first one, at time 0, right after the loop is made) as a
    /// `SimFrame`, with the grey frame when `with_frame`; None before any frame.
    #[pyo3(signature = (with_frame = false))]
    fn latest(&mut self, py: Python<'_>, with_frame: bool) -> PyResult<Option<PySimFrame>> {
        guard(|| {
            let cl = self.live(py)?;
            match latest_of(cl, with_frame) {
                Some((record, found, image)) => {
                    Ok(Some(PySimFrame::new(py, record, found, image)?))
                }
                None => Ok(None),
            }
        })
    }

    /// Runs to the end and returns the result (the loop is finished afterwards).
    fn run(&mut self, py: Python<'_>) -> PyResult<PySimResult> {
        guard(|| self.run_to_end(py, None))
    }

    /// Ends the run now (if it has not ended) and returns the result; the loop is finished
    /// afterwards.
    fn finish(&mut self, py: Python<'_>) -> PyResult<PySimResult> {
        guard(|| self.finish_now(py))
    }

    /// Stops the drivers and closes the emulators without a result (idempotent).
    fn close(&mut self, py: Python<'_>) {
        if let Some(cl) = self.inner.take() {
            py.detach(|| drop(cl));
        }
    }

    /// The camera's current frame: a new `(height, width)` `uint8` array (a copy: the twin
    /// renders the next frame into its own buffer).
    fn frame<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<u8>>> {
        let img = self.peek(py)?.twin().frame().clone();
        gray_to_array(py, img)
    }

    /// Simulated time (s).
    #[getter]
    fn now(&self, py: Python<'_>) -> PyResult<f64> {
        Ok(self.peek(py)?.now())
    }

    /// The controller's mode.
    #[getter]
    fn mode(&self, py: Python<'_>) -> PyResult<&'static str> {
        Ok(self.peek(py)?.controller().mode().name())
    }

    /// Why the run ended, once it has (see `SimResult.end_reason`), else None.
    #[getter]
    fn end_reason(&self, py: Python<'_>) -> PyResult<Option<String>> {
        Ok(self.peek(py)?.end_reason().map(|r| r.to_string()))
    }

    /// Ground truth after the latest physics step (the keys of `SimFrame.truth`).
    #[getter]
    fn truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        truth_dict(py, self.peek(py)?.truth())
    }

    /// Camera frames judged so far.
    #[getter]
    fn frames(&self, py: Python<'_>) -> PyResult<u64> {
        Ok(self.peek(py)?.counters().frames_judged)
    }

    /// What the loop has counted so far (the keys of `SimResult.counters`).
    #[getter]
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        counters_dict(py, self.peek(py)?.counters())
    }

    /// Real time spent so far (s).
    #[getter]
    fn wall_time_s(&self, py: Python<'_>) -> PyResult<f64> {
        Ok(self.peek(py)?.wall_time().as_secs_f64())
    }

    /// Whether the loop is still open (neither finished nor closed).
    #[getter]
    fn is_open(&self) -> bool {
        self.inner.is_some()
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    #[pyo3(signature = (_exc_type = None, _exc = None, _tb = None))]
    fn __exit__(
        &mut self,
        py: Python<'_>,
        _exc_type: Option<&Bound<'_, PyAny>>,
        _exc: Option<&Bound<'_, PyAny>>,
        _tb: Option<&Bound<'_, PyAny>>,
    ) -> bool {
        self.close(py);
        false
    }

    fn __repr__(&self) -> String {
        match &self.inner {
            Some(cl) => format!(
                "ClosedLoop(course='{}', gait='{}', now={:.2}, mode='{}')",
                cl.config().course.name,
                cl.gait().name(),
                cl.now(),
                cl.controller().mode().name()
            ),
            None => "ClosedLoop(closed)".to_string(),
        }
    }
}

/// Runs the closed loop of `config` (default: `SimConfig()`, the demo) to the end and returns
/// its `SimResult`. `on_frame`, when given, is called with each frame's `SimFrame` (without the
/// image; step a `ClosedLoop` yourself for images). The GIL is released while the twin runs.
#[pyfunction]
#[pyo3(signature = (config = None, on_frame = None))]
pub fn run_sim(
    py: Python<'_>,
    config: Option<PyRef<'_, PySimConfig>>,
    on_frame: Option<&Bound<'_, PyAny>>,
) -> PyResult<PySimResult> {
    guard(|| {
        if let Some(cb) = on_frame
            && !cb.is_callable()
        {
            return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                "on_frame must be callable (or None), got {}",
                cb.repr().map(|r| r.to_string()).unwrap_or_default()
            )));
        }
        let mut cl = PyClosedLoop::py_new(py, config, None)?;
        let r = cl.run_to_end(py, on_frame);
        cl.close(py);
        r
    })
}

/// The rows of a run of the thesis's experiment (Tables 3 and 4): a sequence of dicts, one per
/// trial in matrix order (gait, terrain, light, trial), with the CSV's columns
/// (`ExperimentResult.columns()`) as keys; `to_csv()`, `to_markdown()` (one table per gait)
/// and `summary_markdown()` (one line per cell) format them.
#[pyclass(frozen, module = "wheelleg._native", name = "ExperimentResult")]
pub struct PyExperimentResult {
    rows: Vec<TrialRow>,
    retried: u32,
    wall_time_s: f64,
}

/// One trial row as a dict.
fn row_dict<'py>(py: Python<'py>, r: &TrialRow) -> PyResult<Bound<'py, PyDict>> {
    let l = &r.label;
    let m = &r.metrics;
    let d = PyDict::new(py);
    d.set_item("gait", &l.gait)?;
    d.set_item("terrain", &l.course)?;
    d.set_item("lighting_percent", l.lighting_percent)?;
    d.set_item("trial", l.trial)?;
    d.set_item("seed", l.seed)?;
    let metrics = metrics_dict(py, m)?;
    d.update(metrics.as_mapping())?;
    d.set_item("end", &r.end)?;
    Ok(d)
}

#[pymethods]
impl PyExperimentResult {
    /// The CSV's columns, in order (every row dict has them as keys, and a few more:
    /// `frames`, `wheel_odometry_m`).
    #[staticmethod]
    fn columns() -> Vec<&'static str> {
        CSV_COLUMNS.to_vec()
    }

    /// The rows as a list of dicts.
    #[getter]
    fn rows<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let items: PyResult<Vec<_>> = self.rows.iter().map(|r| row_dict(py, r)).collect();
        PyList::new(py, items?)
    }

    /// How many trials were run again after a device failed (see `run_experiment`).
    #[getter]
    fn retried(&self) -> u32 {
        self.retried
    }

    /// Real time the experiment took (s).
    #[getter]
    fn wall_time_s(&self) -> f64 {
        self.wall_time_s
    }

    /// The rows as CSV, with a header line.
    fn to_csv(&self) -> String {
        to_csv(&self.rows)
    }

    /// The rows as markdown: one table per gait (the thesis's Table 3 for six legs, Table 4
    /// for four), its columns and the measured ones.
    fn to_markdown(&self) -> String {
        to_markdown(&self.rows)
    }

    /// One markdown line per cell (gait, terrain, light): the trials' means and counts.
    fn summary_markdown(&self) -> String {
        summary_markdown(&self.rows)
    }

    fn __len__(&self) -> usize {
        self.rows.len()
    }

    fn __getitem__<'py>(&self, py: Python<'py>, index: isize) -> PyResult<Bound<'py, PyDict>> {
        let n = self.rows.len() as isize;
        let i = if index < 0 { index + n } else { index };
        let row = usize::try_from(i)
            .ok()
            .and_then(|i| self.rows.get(i))
            .ok_or_else(|| {
                pyo3::exceptions::PyIndexError::new_err(format!(
                    "row index {index} out of range for {n} rows"
                ))
            })?;
        row_dict(py, row)
    }

    fn __repr__(&self) -> String {
        format!("ExperimentResult(rows={})", self.rows.len())
    }
}

/// Runs every trial of `config` on `config.threads` worker threads and returns the rows in
/// matrix order and how many trials were run again. A trial that failed on a device (an
/// emulator that missed its real-time reply deadline on a busy machine) is run again, up to
/// `retries` more times: simulated time stands still while a reply is late, so a trial run
/// again gives the same row. Other errors, and a device failing every time, end the run with
/// the first error in matrix order, naming the trial.
pub fn run_trials(
    config: &ExperimentConfig,
    retries: u32,
) -> rover_sim::Result<(Vec<TrialRow>, u32)> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};
    let trials = config.trials()?;
    let n = trials.len();
    let next = AtomicUsize::new(0);
    let retried = AtomicU32::new(0);
    let results: Mutex<Vec<Option<rover_sim::Result<TrialRow>>>> = Mutex::new(vec![None; n]);
    let workers = config.threads.clamp(1, n.max(1));
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some((label, c)) = trials.get(i) else {
                        break;
                    };
                    let mut attempt = 0;
                    let r = loop {
                        match run_trial(label.clone(), c.clone()) {
                            Err(rover_sim::Error::Device(_)) if attempt < retries => {
                                attempt += 1;
                                retried.fetch_add(1, Ordering::SeqCst);
                            }
                            other => break other,
                        }
                    };
                    let r = r.map_err(|e| {
                        rover_sim::Error::Device(format!(
                            "{} / {} / {}% / trial {}: {e}",
                            label.gait, label.course, label.lighting_percent, label.trial
                        ))
                    });
                    let mut guard = results.lock().unwrap_or_else(|p| p.into_inner());
                    if let Some(slot) = guard.get_mut(i) {
                        *slot = Some(r);
                    }
                }
            });
        }
    });
    let results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    let rows = results
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(rover_sim::Error::Device("a trial did not run".into()))))
        .collect::<rover_sim::Result<Vec<_>>>()?;
    Ok((rows, retried.into_inner()))
}

/// Runs the thesis's experiment matrix in the twin: every gait x terrain x light x trial
/// (trial `i` with seed `first_seed` + `i`), trials on `threads` worker threads, the GIL
/// released. `terrains`: built-in course names (default the thesis's three: tile-obstacle,
/// sand, solid-then-dune); `lights`: 5, 50, 100 (default all three); `duration_s`: each
/// trial's time limit; `retries`: how many times a trial that failed on a device (an emulator
/// that missed its real-time deadline on a busy machine) is run again, with the same result
/// since simulated time waits for late replies. `trials`: trials per cell; `gaits`: the gaits
/// run (built-in names); `width`, `height`, `fps`: the camera. Bad values raise `ConfigError`.
#[pyfunction]
#[pyo3(signature = (
    trials = 4, gaits = vec!["six-leg".to_string(), "four-leg".to_string()], *,
    terrains = None, lights = None, threads = 2, duration_s = 180.0, first_seed = 1,
    width = 200, height = 150, fps = 10.0, retries = 2
))]
#[allow(clippy::too_many_arguments)]
pub fn run_experiment(
    py: Python<'_>,
    trials: i128,
    gaits: Vec<String>,
    terrains: Option<Vec<String>>,
    lights: Option<Vec<Bound<'_, PyAny>>>,
    threads: i128,
    duration_s: f64,
    first_seed: i128,
    width: i128,
    height: i128,
    fps: f64,
    retries: i128,
) -> PyResult<PyExperimentResult> {
    guard(|| {
        let trials = whole(py, "trials", trials, 1, 100_000u32)?;
        let threads = whole(py, "threads", threads, 1, 256u32)? as usize;
        let retries = whole(py, "retries", retries, 0, 100u32)?;
        let first_seed = whole(py, "first_seed", first_seed, 0, u64::MAX)?;
        let width = whole(py, "width", width, 1, u32::MAX)? as usize;
        let height = whole(py, "height", height, 1, u32::MAX)? as usize;
        let mut config = ExperimentConfig::thesis().map_err(|e| sim_err(py, e))?;
        config.trials = trials;
        config.threads = threads;
        config.first_seed = first_seed;
        if gaits.is_empty() {
            return Err(config_err(py, "gaits must name at least one gait"));
        }
        config.gaits = gaits
            .iter()
            .map(|name| {
                BuiltinGait::from_name(name).ok_or_else(|| {
                    let names: Vec<&str> = BuiltinGait::ALL.iter().map(|g| g.name()).collect();
                    config_err(
                        py,
                        format!("no built-in gait {name:?}: the built-in gaits are {names:?}"),
                    )
                })
            })
            .collect::<PyResult<_>>()?;
        if let Some(names) = terrains {
            if names.is_empty() {
                return Err(config_err(py, "terrains must name at least one course"));
            }
            config.courses = names
                .iter()
                .map(|n| Course::builtin(n).map_err(|e| sim_err(py, e)))
                .collect::<PyResult<_>>()?;
        }
        if let Some(values) = lights {
            if values.is_empty() {
                return Err(config_err(py, "lights must list at least one level"));
            }
            config.lighting_percent = values
                .iter()
                .map(|v| lighting_from(py, v).map(|(_, p)| p))
                .collect::<PyResult<_>>()?;
        }
        check_output_size(py, width, height)?;
        if width.saturating_mul(height) > MAX_SIM_PIXELS {
            return Err(config_err(
                py,
                format!("a {width}x{height} camera is larger than a simulation renders"),
            ));
        }
        config.base.width = width;
        config.base.height = height;
        config.base.fps = fps;
        config.base.duration_s = duration_s;
        config.base.validate().map_err(|e| sim_err(py, e))?;
        twin_camera(width, height).map_err(|e| sim_err(py, e))?;
        let start = std::time::Instant::now();
        let (rows, retried) = py
            .detach(|| run_trials(&config, retries))
            .map_err(|e| sim_err(py, e))?;
        Ok(PyExperimentResult {
            rows,
            retried,
            wall_time_s: start.elapsed().as_secs_f64(),
        })
    })
}

/// Adds this module's classes and functions to `m`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySimConfig>()?;
    m.add_class::<PySimFrame>()?;
    m.add_class::<PyDetection>()?;
    m.add_class::<PySimResult>()?;
    m.add_class::<PyClosedLoop>()?;
    m.add_class::<PyExperimentResult>()?;
    m.add_function(wrap_pyfunction!(run_sim, m)?)?;
    m.add_function(wrap_pyfunction!(run_experiment, m)?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{class_name, message, with_py};
    use rover_hal::reconfig::Mode;

    #[test]
    fn sim_errors_map_to_their_kinds() {
        use rover_sim::Error as E;
        assert_eq!(sim_kind(&E::UnknownCourse("moon".into())), Kind::Config);
        assert_eq!(sim_kind(&E::param("fps", 0, "must be > 0")), Kind::Config);
        let toml = E::CourseToml {
            course: "c".into(),
            reason: "r".into(),
        };
        assert_eq!(sim_kind(&toml), Kind::Config);
        assert_eq!(sim_kind(&E::Device("gone".into())), Kind::Device);
        assert_eq!(sim_kind(&E::Vision("v".into())), Kind::Wheelleg);
        assert_eq!(sim_kind(&E::Frame("f".into())), Kind::Wheelleg);
    }

    #[test]
    fn lighting_accepts_percentages_and_names_only() {
        with_py(|py| {
            let value = |code: &str| py.eval(&std::ffi::CString::new(code).unwrap(), None, None);
            for (code, percent) in [
                ("5", 5),
                ("50", 50),
                ("100", 100),
                ("'glowstick'", 5),
                ("' Lamp '", 50),
                ("'fluorescent'", 100),
                ("'50%'", 50),
            ] {
                let (light, p) = lighting_from(py, &value(code).unwrap()).unwrap();
                assert_eq!(p, percent, "{code}");
                assert_eq!(light, Lighting::thesis_percent(percent).unwrap());
            }
            for code in ["42", "-5", "True", "'candle'", "2.5", "None", "10**30"] {
                let e = lighting_from(py, &value(code).unwrap()).unwrap_err();
                assert_eq!(class_name(py, &e), "ConfigError", "{code}");
                assert!(message(py, &e).contains("5, 50 or 100"), "{code}");
            }
        });
    }

    #[test]
    fn gaits_by_name_and_unknown_names_refused() {
        with_py(|py| {
            let name = pyo3::types::PyString::new(py, "six-leg").into_any();
            assert_eq!(
                gait_from(py, &name).unwrap(),
                SimGait::Builtin(BuiltinGait::SixLeg)
            );
            let bad = pyo3::types::PyString::new(py, "eight-leg").into_any();
            let e = gait_from(py, &bad).unwrap_err();
            assert_eq!(class_name(py, &e), "ConfigError");
            assert!(message(py, &e).contains("four-leg"));
        });
    }

    #[test]
    fn mode_and_action_names_match_the_controller_bindings() {
        assert_eq!(Mode::StoppingWheels.name(), "stopping_wheels");
        assert_eq!(Mode::GaveUp.name(), "gave_up");
        assert_eq!(Action::StopWheels.kind_name(), "stop_wheels");
        assert_eq!(Action::GiveUp { deployments: 2 }.kind_name(), "give_up");
    }
}
