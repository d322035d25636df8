//! Gaits, the rover configuration and the reconfiguration controller of rover-hal.

use crate::devices::{limits_dict, servo_limits};
use crate::errors::{config_err, guard, hal_err};
use crate::pipeline::{PyCamera, PyVerdict};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rover_hal::config::{GaitChoice, MotorKind, RoverConfig, ServoKind};
use rover_hal::gait::{BuiltinGait, Gait, Phase, Pose, Units};
use rover_hal::limits::ServoLimits;
use rover_hal::reconfig::{Action, ReconfigController, ReconfigParams, Transition};
use rover_hal::servo::ServoTarget;

/// The name of a phase.
fn phase_name(p: Phase) -> &'static str {
    match p {
        Phase::Initial => "initial",
        Phase::Deploy => "deploy",
        Phase::Step => "step",
        Phase::Retract => "retract",
    }
}

/// `(name, {channel: value}, duration_s)` of a pose.
fn pose_tuple<'py>(py: Python<'py>, p: &Pose) -> PyResult<(String, Bound<'py, PyDict>, f64)> {
    let d = PyDict::new(py);
    for &(c, v) in &p.targets {
        d.set_item(c, v)?;
    }
    Ok((p.name.clone(), d, p.duration.as_secs_f64()))
}

/// `[(channel, pulse_us), ...]` of servo targets.
fn target_pairs(t: &[ServoTarget]) -> Vec<(u8, u16)> {
    t.iter().map(|t| (t.channel, t.pulse_us)).collect()
}

/// Limits from Python for gait methods: None means 500-2500 us on all 32 channels.
fn gait_limits(py: Python<'_>, limits: Option<&Bound<'_, PyAny>>) -> PyResult<ServoLimits> {
    servo_limits(py, limits, rover_hal::limits::MAX_CHANNELS as u8)
}

/// A gait: an initial pose and the poses of the leg cycle (deploy, steps, retract), each a
/// group move of servo values held for a duration.
#[pyclass(frozen, module = "wheelleg._native", name = "Gait")]
pub struct PyGait {
    /// The Rust value.
    pub inner: Gait,
}

#[pymethods]
impl PyGait {
    /// The built-in gait `name`: `"six-leg"` (the thesis's Appendix A), `"four-leg"`, `"ripple"`.
    #[staticmethod]
    fn builtin(py: Python<'_>, name: &str) -> PyResult<Self> {
        let g = BuiltinGait::from_name(name).ok_or_else(|| {
            let names: Vec<&str> = BuiltinGait::ALL.iter().map(|g| g.name()).collect();
            config_err(
                py,
                format!("no built-in gait {name:?}: the built-in gaits are {names:?}"),
            )
        })?;
        let inner = g.load().map_err(|e| hal_err(py, e))?;
        Ok(PyGait { inner })
    }

    /// The names of the built-in gaits.
    #[staticmethod]
    fn builtin_names() -> Vec<&'static str> {
        BuiltinGait::ALL.iter().map(|g| g.name()).collect()
    }

    /// A gait from `text`, the text of a gait TOML file.
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str) -> PyResult<Self> {
        guard(|| {
            let inner = Gait::from_toml(text).map_err(|e| hal_err(py, e))?;
            Ok(PyGait { inner })
        })
    }

    /// The gait's name.
    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    /// How many legs it walks on.
    #[getter]
    fn legs(&self) -> u8 {
        self.inner.legs()
    }

    /// The unit of its servo values: `"qwerk"` (0-255, mapped onto each channel's limits) or
    /// `"us"` (pulse widths).
    #[getter]
    fn units(&self) -> &'static str {
        match self.inner.units() {
            Units::Qwerk => "qwerk",
            Units::Microseconds => "us",
        }
    }

    /// The leg-cycle poses, in order: `(name, {channel: value}, duration_s)`.
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Vec<(String, Bound<'py, PyDict>, f64)>> {
        self.inner
            .poses()
            .iter()
            .map(|p| pose_tuple(py, p))
            .collect()
    }

    /// The phase of each pose in `poses`: `"deploy"`, `"step"` or `"retract"`.
    #[getter]
    fn phases(&self) -> Vec<&'static str> {
        self.inner
            .poses()
            .iter()
            .map(|p| phase_name(p.phase))
            .collect()
    }

    /// The initial pose, sent after connecting: `(name, {channel: value}, duration_s)`.
    #[getter]
    fn initial_pose<'py>(&self, py: Python<'py>) -> PyResult<(String, Bound<'py, PyDict>, f64)> {
        pose_tuple(py, self.inner.initial_pose())
    }

    /// Checks every pose against `limits` (`{channel: (min_us, max_us)}`; None: 500-2500 us
    /// on channels 0-31); `ConfigError` names the gait, the pose and the channel.
    #[pyo3(signature = (limits = None))]
    fn validate(&self, py: Python<'_>, limits: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let l = gait_limits(py, limits)?;
        self.inner.validate(&l).map_err(|e| hal_err(py, e))
    }

    /// The servo targets `[(channel, pulse_us), ...]` of pose `pose` under `limits`.
    #[pyo3(signature = (pose, limits = None))]
    fn targets(
        &self,
        py: Python<'_>,
        pose: usize,
        limits: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Vec<(u8, u16)>> {
        let l = gait_limits(py, limits)?;
        if pose >= self.inner.poses().len() {
            return Err(config_err(
                py,
                format!(
                    "pose {pose} does not exist: gait `{}` has {} poses",
                    self.inner.name(),
                    self.inner.poses().len()
                ),
            ));
        }
        let t = self.inner.targets(pose, &l).map_err(|e| hal_err(py, e))?;
        Ok(target_pairs(&t))
    }

    /// The servo targets of the initial pose under `limits`.
    #[pyo3(signature = (limits = None))]
    fn initial_targets(
        &self,
        py: Python<'_>,
        limits: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Vec<(u8, u16)>> {
        let l = gait_limits(py, limits)?;
        let t = self.inner.initial_targets(&l).map_err(|e| hal_err(py, e))?;
        Ok(target_pairs(&t))
    }

    fn __repr__(&self) -> String {
        format!(
            "Gait(name={:?}, legs={}, poses={})",
            self.inner.name(),
            self.inner.legs(),
            self.inner.poses().len()
        )
    }
}

/// A whole rover configuration from its TOML text: servo and motor controllers (ports, baud
/// rates, limits), gait, camera mount, detector and controller parameters.
#[pyclass(frozen, module = "wheelleg._native", name = "RoverConfig")]
pub struct PyRoverConfig {
    inner: RoverConfig,
}

#[pymethods]
impl PyRoverConfig {
    /// Parses and validates `text`; `ConfigError` names the offending field.
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str) -> PyResult<Self> {
        guard(|| {
            let inner = RoverConfig::from_toml(text).map_err(|e| hal_err(py, e))?;
            Ok(PyRoverConfig { inner })
        })
    }

    /// `[servo]`: `kind` (`"ssc32"` / `"maestro"`), `port`, `baud`, `device` (Maestro Pololu
    /// device number or None), `limits` `{channel: (min_us, max_us)}`, `home`
    /// `{channel: pulse_us}` or None.
    #[getter]
    fn servo<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.inner.servo;
        let d = PyDict::new(py);
        d.set_item(
            "kind",
            match s.kind {
                ServoKind::Ssc32 => "ssc32",
                ServoKind::Maestro => "maestro",
            },
        )?;
        d.set_item("port", &s.port)?;
        d.set_item("baud", s.baud)?;
        d.set_item("device", s.device)?;
        d.set_item("limits", limits_dict(py, &s.limits)?)?;
        match &s.home {
            Some(h) => {
                let hd = PyDict::new(py);
                for t in h {
                    hd.set_item(t.channel, t.pulse_us)?;
                }
                d.set_item("home", hd)?;
            }
            None => d.set_item("home", py.None())?,
        }
        Ok(d)
    }

    /// The servo limits, `{channel: (min_us, max_us)}`.
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        limits_dict(py, &self.inner.servo.limits)
    }

    /// `[motor]`: `kind` (`"roboclaw"` / `"sabertooth"`), `port`, `baud`, `address`,
    /// `serial_timeout_s`.
    #[getter]
    fn motor<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = &self.inner.motor;
        let d = PyDict::new(py);
        d.set_item(
            "kind",
            match m.kind {
                MotorKind::RoboClaw => "roboclaw",
                MotorKind::Sabertooth => "sabertooth",
            },
        )?;
        d.set_item("port", &m.port)?;
        d.set_item("baud", m.baud)?;
        d.set_item("address", m.address)?;
        d.set_item("serial_timeout_s", m.serial_timeout.as_secs_f64())?;
        Ok(d)
    }

    /// The gait as written: a built-in name or a file path (see `gait_is_file`).
    #[getter]
    fn gait(&self) -> String {
        match &self.inner.gait {
            GaitChoice::Builtin(b) => b.name().to_owned(),
            GaitChoice::File(f) => f.clone(),
        }
    }

    /// Whether `gait` names a file (to read and pass to `load_gait`).
    #[getter]
    fn gait_is_file(&self) -> bool {
        matches!(self.inner.gait, GaitChoice::File(_))
    }

    /// `[camera]`: `source` (str or None), `height_m`, `tilt_deg`, `hfov_deg`, `width`,
    /// `height`.
    #[getter]
    fn camera<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = &self.inner.camera;
        let d = PyDict::new(py);
        d.set_item("source", c.source.clone())?;
        d.set_item("height_m", c.height_m)?;
        d.set_item("tilt_deg", c.tilt_deg)?;
        d.set_item("hfov_deg", c.hfov_deg)?;
        d.set_item("width", c.width)?;
        d.set_item("height", c.height)?;
        Ok(d)
    }

    /// `[detector]`: `tau_s`, `alpha`.
    #[getter]
    fn detector<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = &self.inner.detector;
        let d = PyDict::new(py);
        d.set_item("tau_s", c.tau_s)?;
        d.set_item("alpha", c.alpha)?;
        Ok(d)
    }

    /// `[controller]` (with `drive_speed` from `[drive]`): `drive_speed`, `stop_settle_s`,
    /// `settle_s`, `max_deployments`, `leg_cycles_per_deployment`, `drive_refresh_s`,
    /// `confirm_stuck_s`, `escalation_cycles`, `restall_window_s`, `restall_confirm_s`,
    /// `mobility_confirm_s`.
    #[getter]
    fn controller<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        params_dict(py, &self.inner.controller)
    }

    /// The camera model of the mount.
    fn camera_model(&self, py: Python<'_>) -> PyResult<PyCamera> {
        let inner = self
            .inner
            .camera
            .camera_model()
            .map_err(|e| hal_err(py, e))?;
        Ok(PyCamera { inner })
    }

    /// The gait, validated against the servo limits: the built-in one, or the one parsed from
    /// `file_contents` (the text of the file `gait` names).
    #[pyo3(signature = (file_contents = None))]
    fn load_gait(&self, py: Python<'_>, file_contents: Option<&str>) -> PyResult<PyGait> {
        let inner = self
            .inner
            .load_gait(file_contents)
            .map_err(|e| hal_err(py, e))?;
        Ok(PyGait { inner })
    }

    /// The pose to send after connecting, `[(channel, pulse_us), ...]`: `[servo.home]` if
    /// given, else the initial pose of `gait`.
    fn home_targets(&self, py: Python<'_>, gait: PyRef<'_, PyGait>) -> PyResult<Vec<(u8, u16)>> {
        let t = self
            .inner
            .home_targets(&gait.inner)
            .map_err(|e| hal_err(py, e))?;
        Ok(target_pairs(&t))
    }

    /// A `ReconfigController` for `gait` with this configuration's controller parameters.
    fn controller_for(
        &self,
        py: Python<'_>,
        gait: PyRef<'_, PyGait>,
    ) -> PyResult<PyReconfigController> {
        let inner = ReconfigController::new(self.inner.controller, gait.inner.leg_cycle())
            .map_err(|e| hal_err(py, e))?;
        Ok(PyReconfigController { inner })
    }

    fn __repr__(&self) -> String {
        format!(
            "RoverConfig(servo={} on {}, motor={} on {}, gait={:?})",
            self.inner.servo.kind,
            self.inner.servo.port,
            self.inner.motor.kind,
            self.inner.motor.port,
            self.gait()
        )
    }
}

/// The controller parameters as a dict.
fn params_dict<'py>(py: Python<'py>, p: &ReconfigParams) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("drive_speed", p.drive_speed)?;
    d.set_item("stop_settle_s", p.stop_settle_s)?;
    d.set_item("settle_s", p.settle_s)?;
    d.set_item("max_deployments", p.max_deployments)?;
    d.set_item("leg_cycles_per_deployment", p.leg_cycles_per_deployment)?;
    d.set_item("drive_refresh_s", p.drive_refresh_s)?;
    d.set_item("confirm_stuck_s", p.confirm_stuck_s)?;
    d.set_item("escalation_cycles", p.escalation_cycles)?;
    d.set_item("restall_window_s", p.restall_window_s)?;
    d.set_item("restall_confirm_s", p.restall_confirm_s)?;
    d.set_item("mobility_confirm_s", p.mobility_confirm_s)?;
    Ok(d)
}

/// What the controller asks the rover to do: `kind` is `"drive"` (with `speed`),
/// `"stop_wheels"`, `"deploy_legs"` / `"gait_step"` / `"retract_legs"` (with `pose`, an index
/// into `Gait.poses`, and `duration_s`), `"reset_detector"` or `"give_up"` (with
/// `deployments`).
#[pyclass(frozen, eq, module = "wheelleg._native", name = "Action")]
#[derive(Debug, Clone, PartialEq)]
pub struct PyAction {
    inner: Action,
}

#[pymethods]
impl PyAction {
    /// The action's kind.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind_name()
    }

    /// Wheel duty in [-1, 1] for `"drive"`, else None.
    #[getter]
    fn speed(&self) -> Option<f32> {
        match self.inner {
            Action::Drive { speed } => Some(speed),
            _ => None,
        }
    }

    /// The pose index for the leg actions, else None.
    #[getter]
    fn pose(&self) -> Option<usize> {
        self.inner.pose().map(|(p, _)| p)
    }

    /// The group-move duration in seconds for the leg actions, else None.
    #[getter]
    fn duration_s(&self) -> Option<f64> {
        self.inner.pose().map(|(_, d)| d.as_secs_f64())
    }

    /// Consecutive failed deployments for `"give_up"`, else None.
    #[getter]
    fn deployments(&self) -> Option<u32> {
        match self.inner {
            Action::GiveUp { deployments } => Some(deployments),
            _ => None,
        }
    }

    /// Whether this moves the legs.
    #[getter]
    fn is_leg_action(&self) -> bool {
        self.inner.is_leg_action()
    }

    /// `{kind, speed, pose, duration_s, deployments}` (JSON-ready).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("kind", self.kind())?;
        d.set_item("speed", self.speed())?;
        d.set_item("pose", self.pose())?;
        d.set_item("duration_s", self.duration_s())?;
        d.set_item("deployments", self.deployments())?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        match self.inner {
            Action::Drive { speed } => format!("Action(kind='drive', speed={speed:?})"),
            Action::GiveUp { deployments } => {
                format!("Action(kind='give_up', deployments={deployments})")
            }
            a => match a.pose() {
                Some((p, d)) => format!(
                    "Action(kind='{}', pose={p}, duration_s={:?})",
                    a.kind_name(),
                    d.as_secs_f64()
                ),
                None => format!("Action(kind='{}')", a.kind_name()),
            },
        }
    }
}

/// A transition as a dict.
fn transition_dict<'py>(py: Python<'py>, t: &Transition) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("time", t.time)?;
    d.set_item("from", t.from.name())?;
    d.set_item("to", t.to.name())?;
    d.set_item("cause", t.cause.to_string())?;
    Ok(d)
}

/// Actions as Python objects.
fn actions(v: Vec<Action>) -> Vec<PyAction> {
    v.into_iter().map(|inner| PyAction { inner }).collect()
}

/// The reconfiguration controller (thesis Figure 6): verdicts and the time in, wheel and leg
/// actions out. Sans-io: it reads no clock and touches no device; times are the caller's
/// seconds. Call `start(now)` first, then `on_verdict` for each verdict and `tick` regularly.
///
/// A controller walking with `gait` (a `Gait`); the defaults are rover-hal's. Bad values raise
/// `ConfigError`.
///
/// - `max_deployments`: consecutive deployments without regained mobility before giving up;
///   `drive_speed`: the wheel duty in [-1, 1] while driving.
/// - `stop_settle_s`: seconds between stopping the wheels and the first leg pose; `settle_s`:
///   seconds after starting and after a leg cycle during which verdicts are ignored.
/// - `leg_cycles_per_deployment`: leg cycles per deployment (the thesis's Java: 3);
///   `escalation_cycles`: a deployment after failed ones plays up to this many more leg
///   cycles, one more per failure.
/// - `drive_refresh_s`: repeat the drive action this often, for the motors' watchdog.
/// - `confirm_stuck_s`: the legs deploy once Stuck verdicts have held this long (0: at the
///   first, as the thesis).
/// - `restall_window_s`: Stuck again this soon after the legs retracted (no Moving verdict
///   since) is a re-stall, which confirms after `restall_confirm_s` (`restall_window_s = 0`
///   turns the rule off).
/// - `mobility_confirm_s`: after a deployment, Moving verdicts must hold this long, with no
///   Stuck or Unknown verdict between them, for mobility to count as regained (the failure
///   count reset, the re-stall rule off); 0 lets the first Moving verdict count.
#[pyclass(module = "wheelleg._native", name = "ReconfigController")]
pub struct PyReconfigController {
    inner: ReconfigController,
}

// The Python defaults of `confirm_stuck_s`, `restall_window_s`, `restall_confirm_s` and
// `mobility_confirm_s` are written as literals (so that they show in the signature); they must
// stay rover-hal's.
const _: () = assert!(rover_hal::reconfig::DEFAULT_CONFIRM_STUCK_S == 4.0);
const _: () = assert!(rover_hal::reconfig::DEFAULT_RESTALL_WINDOW_S == 8.0);
const _: () = assert!(rover_hal::reconfig::DEFAULT_RESTALL_CONFIRM_S == 2.0);
const _: () = assert!(rover_hal::reconfig::DEFAULT_MOBILITY_CONFIRM_S == 2.0);

#[pymethods]
impl PyReconfigController {
    /// A controller (its parameters are described in the class's doc comment: pyo3 drops this
    /// one).
    #[new]
    #[pyo3(signature = (
        gait, max_deployments = 8, drive_speed = 0.5, *, stop_settle_s = 2.0, settle_s = 2.0,
        leg_cycles_per_deployment = 1, drive_refresh_s = 0.5,
        confirm_stuck_s = 4.0, escalation_cycles = 0, restall_window_s = 8.0,
        restall_confirm_s = 2.0, mobility_confirm_s = 2.0
    ))]
    #[allow(clippy::too_many_arguments)]
    fn py_new(
        py: Python<'_>,
        gait: PyRef<'_, PyGait>,
        max_deployments: u32,
        drive_speed: f32,
        stop_settle_s: f64,
        settle_s: f64,
        leg_cycles_per_deployment: u32,
        drive_refresh_s: f64,
        confirm_stuck_s: f64,
        escalation_cycles: u32,
        restall_window_s: f64,
        restall_confirm_s: f64,
        mobility_confirm_s: f64,
    ) -> PyResult<Self> {
        let params = ReconfigParams {
            drive_speed,
            stop_settle_s,
            settle_s,
            max_deployments,
            leg_cycles_per_deployment,
            drive_refresh_s,
            confirm_stuck_s,
            escalation_cycles,
            restall_window_s,
            restall_confirm_s,
            mobility_confirm_s,
        };
        let inner =
            ReconfigController::new(params, gait.inner.leg_cycle()).map_err(|e| hal_err(py, e))?;
        Ok(PyReconfigController { inner })
    }

    /// Starts driving at `now`.
    fn start(&mut self, py: Python<'_>, now: f64) -> PyResult<Vec<PyAction>> {
        guard(|| {
            self.inner
                .start(now)
                .map(actions)
                .map_err(|e| hal_err(py, e))
        })
    }

    /// Stops everything at `now` (wheels stopped, legs left where they are).
    fn halt(&mut self, py: Python<'_>, now: f64) -> PyResult<Vec<PyAction>> {
        guard(|| {
            self.inner
                .halt(now)
                .map(actions)
                .map_err(|e| hal_err(py, e))
        })
    }

    /// Feeds `verdict`, the detector's; returns the actions to carry out, in order.
    fn on_verdict(
        &mut self,
        py: Python<'_>,
        verdict: PyRef<'_, PyVerdict>,
    ) -> PyResult<Vec<PyAction>> {
        guard(|| {
            self.inner
                .on_verdict(&verdict.inner)
                .map(actions)
                .map_err(|e| hal_err(py, e))
        })
    }

    /// Advances the time to `now`; returns the actions due (the next pose, driving again).
    fn tick(&mut self, py: Python<'_>, now: f64) -> PyResult<Vec<PyAction>> {
        guard(|| {
            self.inner
                .tick(now)
                .map(actions)
                .map_err(|e| hal_err(py, e))
        })
    }

    /// Reports that pose `pose_done` has finished at `now` (earlier than its duration, e.g.
    /// from the servo controller's `is_moving()`).
    fn on_gait_progress(
        &mut self,
        py: Python<'_>,
        now: f64,
        pose_done: usize,
    ) -> PyResult<Vec<PyAction>> {
        guard(|| {
            self.inner
                .on_gait_progress(now, pose_done)
                .map(actions)
                .map_err(|e| hal_err(py, e))
        })
    }

    /// The mode: `"idle"`, `"driving"`, `"stopping_wheels"`, `"deploying"`, `"stepping"`,
    /// `"retracting"`, `"gave_up"` or `"halted"`.
    #[getter]
    fn mode(&self) -> &'static str {
        self.inner.mode().name()
    }

    /// Every mode change so far: dicts `{time, from, to, cause}` (cause in words).
    #[getter]
    fn transitions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let v: PyResult<Vec<_>> = self
            .inner
            .transitions()
            .iter()
            .map(|t| transition_dict(py, t))
            .collect();
        PyList::new(py, v?)
    }

    /// Consecutive deployments without regained mobility.
    #[getter]
    fn failed_deployments(&self) -> u32 {
        self.inner.failed_deployments()
    }

    /// Deployments since the start.
    #[getter]
    fn total_deployments(&self) -> u32 {
        self.inner.total_deployments()
    }

    /// The gait pose being played, or None.
    #[getter]
    fn current_pose(&self) -> Option<usize> {
        self.inner.current_pose()
    }

    /// The controller's parameters, a dict.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        params_dict(py, self.inner.params())
    }

    fn __repr__(&self) -> String {
        format!(
            "ReconfigController(mode='{}', failed_deployments={})",
            self.inner.mode().name(),
            self.inner.failed_deployments()
        )
    }
}

/// Adds this module's classes to `m`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGait>()?;
    m.add_class::<PyRoverConfig>()?;
    m.add_class::<PyAction>()?;
    m.add_class::<PyReconfigController>()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{class_name, message, with_py};

    #[test]
    fn builtin_gaits_load_and_unknown_names_are_refused() {
        with_py(|py| {
            for name in PyGait::builtin_names() {
                let g = PyGait::builtin(py, name).unwrap();
                assert_eq!(g.name(), name);
                assert_eq!(g.poses(py).unwrap().len(), g.phases().len());
                assert!(g.phases().contains(&"step"));
                g.validate(py, None).unwrap();
            }
            let e = PyGait::builtin(py, "eight-leg").err().unwrap();
            assert_eq!(class_name(py, &e), "ConfigError");
            assert!(message(py, &e).contains("six-leg"));
            let g = PyGait::builtin(py, "six-leg").unwrap();
            let n = g.poses(py).unwrap().len();
            let e = g.targets(py, n, None).unwrap_err();
            assert_eq!(class_name(py, &e), "ConfigError");
            let t = g.targets(py, 0, None).unwrap();
            assert!(t.iter().all(|&(_, us)| (500..=2500).contains(&us)));
            let e = PyGait::from_toml(py, "not = [valid").err().unwrap();
            assert_eq!(class_name(py, &e), "ConfigError");
        });
    }

    #[test]
    fn actions_expose_their_fields() {
        let drive = PyAction {
            inner: Action::Drive { speed: 0.5 },
        };
        assert_eq!(
            (drive.kind(), drive.speed(), drive.pose()),
            ("drive", Some(0.5), None)
        );
        assert_eq!(drive.__repr__(), "Action(kind='drive', speed=0.5)");
        let step = PyAction {
            inner: Action::GaitStep {
                pose: 3,
                duration: std::time::Duration::from_millis(2500),
            },
        };
        assert_eq!(
            (step.kind(), step.pose(), step.duration_s()),
            ("gait_step", Some(3), Some(2.5))
        );
        assert!(step.is_leg_action());
        let give_up = PyAction {
            inner: Action::GiveUp { deployments: 8 },
        };
        assert_eq!(
            (give_up.kind(), give_up.deployments()),
            ("give_up", Some(8))
        );
        assert!(!give_up.is_leg_action());
    }

    /// A controller with the binding's defaults but for the deployments allowed, the
    /// confirmation time and the re-stall rule's window and confirmation (the constructor
    /// takes every parameter positionally).
    fn controller(
        py: Python<'_>,
        g: &Py<PyGait>,
        max_deployments: u32,
        confirm_stuck_s: f64,
        (restall_window_s, restall_confirm_s): (f64, f64),
    ) -> PyResult<PyReconfigController> {
        PyReconfigController::py_new(
            py,
            g.borrow(py),
            max_deployments,
            0.5,
            2.0,
            2.0,
            1,
            0.5,
            confirm_stuck_s,
            0,
            restall_window_s,
            restall_confirm_s,
            rover_hal::reconfig::DEFAULT_MOBILITY_CONFIRM_S,
        )
    }

    #[test]
    fn controller_stops_the_wheels_on_stuck_and_logs_it() {
        with_py(|py| {
            let g = Py::new(py, PyGait::builtin(py, "six-leg").unwrap()).unwrap();
            // with the default confirmation (4 s), one Stuck verdict does not stop the wheels
            let mut held = controller(py, &g, 8, 4.0, (8.0, 2.0)).unwrap();
            held.start(py, 0.0).unwrap();
            let blip = Py::new(py, PyVerdict::py_new(py, "stuck", 3.0).unwrap()).unwrap();
            let actions = held.on_verdict(py, blip.borrow(py)).unwrap();
            assert!(actions.iter().all(|a| a.kind() != "stop_wheels"));
            assert_eq!(held.mode(), "driving");
            // without it (0 s: the thesis), the first Stuck verdict does
            let mut c = controller(py, &g, 8, 0.0, (0.0, 0.0)).unwrap();
            assert_eq!(c.mode(), "idle");
            let started = c.start(py, 0.0).unwrap();
            assert!(started.iter().any(|a| a.kind() == "drive"));
            let stuck = Py::new(py, PyVerdict::py_new(py, "stuck", 3.0).unwrap()).unwrap();
            let actions = c.on_verdict(py, stuck.borrow(py)).unwrap();
            assert_eq!(actions.first().map(|a| a.kind()), Some("stop_wheels"));
            assert_eq!(c.mode(), "stopping_wheels");
            let log = c.transitions(py).unwrap();
            assert_eq!(log.len(), 2);
            let bad = controller(py, &g, 0, 4.0, (8.0, 2.0));
            assert_eq!(class_name(py, &bad.err().unwrap()), "ConfigError");
        });
    }
}
