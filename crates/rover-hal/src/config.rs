//! The rover's configuration, from TOML: servo and motor controllers (ports, baud rates, channel
//! limits), drive speed, gait, camera mount, detector and controller parameters.
//!
//! [`RoverConfig::from_toml`] parses text (reading the file is the caller's job) and checks every
//! field; an error ([`Error::Config`]) names the field, e.g. `servo.baud` or `servo.limits.3`.
//! Unknown keys are refused, so a misspelt key never silently falls back to a default. See
//! `examples/rover.toml` in the crate for a commented configuration of the thesis's robot.
//!
//! ```
//! use rover_hal::config::{MotorKind, RoverConfig, ServoKind};
//!
//! let cfg = RoverConfig::from_toml(r#"
//!     gait = "four-leg"
//!
//!     [servo]
//!     kind = "ssc32"
//!     port = "/dev/ttyUSB0"
//!     baud = 115200
//!     [servo.limits]
//!     "0-15" = [1100, 1900]
//!
//!     [motor]
//!     kind = "roboclaw"
//!     port = "/dev/ttyACM0"
//!     baud = 38400
//!     address = 128
//!     serial_timeout_ms = 500
//! "#)?;
//! assert_eq!(cfg.servo.kind, ServoKind::Ssc32);
//! assert_eq!(cfg.motor.kind, MotorKind::RoboClaw);
//! assert_eq!(cfg.servo.limits.get(15).map(|l| l.max_us), Some(1900));
//! let gait = cfg.load_gait(None)?; // a built-in gait: no file to read
//! assert_eq!(gait.legs(), 4);
//! # Ok::<(), rover_hal::Error>(())
//! ```

use std::collections::BTreeMap;
use std::fmt;
use std::time::Duration;

use serde::Deserialize;

use crate::gait::{BuiltinGait, Gait};
use crate::limits::{ChannelLimits, MAX_CHANNELS, ServoLimits};
use crate::reconfig::ReconfigParams;
use crate::servo::ServoTarget;
use crate::{Error, Result};

/// Which servo controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
pub enum ServoKind {
    /// Lynxmotion SSC-32 / SSC-32U (`kind = "ssc32"`).
    #[serde(rename = "ssc32")]
    Ssc32,
    /// Pololu Maestro (`kind = "maestro"`).
    #[serde(rename = "maestro")]
    Maestro,
}

/// Which motor controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
pub enum MotorKind {
    /// Basicmicro RoboClaw, packet serial (`kind = "roboclaw"`).
    #[serde(rename = "roboclaw")]
    RoboClaw,
    /// Dimension Engineering Sabertooth, packetized serial (`kind = "sabertooth"`).
    #[serde(rename = "sabertooth")]
    Sabertooth,
}

impl fmt::Display for ServoKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ServoKind::Ssc32 => "SSC-32",
            ServoKind::Maestro => "Maestro",
        })
    }
}

impl fmt::Display for MotorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            MotorKind::RoboClaw => "RoboClaw",
            MotorKind::Sabertooth => "Sabertooth",
        })
    }
}

/// Baud rates the SSC-32 can be set to.
pub const SSC32_BAUDS: [u32; 4] = [2400, 9600, 38400, 115200];
/// Baud rates of the RoboClaw's packet serial mode.
pub const ROBOCLAW_BAUDS: [u32; 8] = [2400, 9600, 19200, 38400, 57600, 115200, 230400, 460800];
/// Baud rates of the Sabertooth's packetized serial mode (command 15).
pub const SABERTOOTH_BAUDS: [u32; 4] = [2400, 9600, 19200, 38400];
/// The Maestro detects its baud rate automatically between these (inclusive).
pub const MAESTRO_BAUD_RANGE: (u32, u32) = (200, 250_000);

/// The servo controller: `[servo]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoConfig {
    /// Which controller (`kind`).
    pub kind: ServoKind,
    /// Serial port path (`port`), e.g. `/dev/ttyUSB0`.
    pub port: String,
    /// Baud rate (`baud`).
    pub baud: u32,
    /// Maestro device number for the Pololu protocol (`device`, 0-127); `None` for the compact
    /// protocol. Not allowed for the SSC-32.
    pub device: Option<u8>,
    /// Per-channel pulse limits (`[servo.limits]`: `channel = [min_us, max_us]`, or a range of
    /// channels `"first-last" = [min_us, max_us]`). A channel not listed is disabled.
    pub limits: ServoLimits,
    /// Pose sent after connecting (`[servo.home]`: `channel = pulse_us`), instead of the gait's
    /// initial pose; ascending by channel.
    pub home: Option<Vec<ServoTarget>>,
}

/// The motor controller: `[motor]`.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorConfig {
    /// Which controller (`kind`).
    pub kind: MotorKind,
    /// Serial port path (`port`).
    pub port: String,
    /// Baud rate (`baud`).
    pub baud: u32,
    /// Packet address (`address`, 128-135 = 0x80-0x87).
    pub address: u8,
    /// The device's own serial timeout (`serial_timeout_ms`, a multiple of 100 ms; the motors
    /// stop when no packet arrives in that time): 100-25500 ms for the RoboClaw, 100-12700 ms for
    /// the Sabertooth.
    pub serial_timeout: Duration,
}

/// Which gait to walk with: `gait = "six-leg"` (a built-in name) or `gait = "path/to/gait.toml"`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GaitChoice {
    /// A built-in gait.
    Builtin(BuiltinGait),
    /// A gait file (ends with `.toml`), as written in the configuration: the caller resolves it
    /// (relative to the configuration file, usually) and reads it.
    File(String),
}

/// The camera mount: `[camera]`. Defaults: the thesis's robot (Section 3.1.2).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraMount {
    /// What to capture from (`source`): a camera index, a device path, a video file or a stream
    /// URL, opened by the driver; `None` for its default camera.
    pub source: Option<String>,
    /// Lens height above the ground in metres (`height_m`); default 0.23876 (9.4 in).
    pub height_m: f64,
    /// Downward tilt in degrees (`tilt_deg`, in (0, 90)); default 38.81.
    pub tilt_deg: f64,
    /// Horizontal field of view in degrees (`hfov_deg`, in (0, 180)); default 50 (an
    /// assumption: the thesis gives none).
    pub hfov_deg: f64,
    /// Width of the frames the pipeline sees, in pixels (`width`); default 200.
    pub width: usize,
    /// Height of the frames the pipeline sees, in pixels (`height`); default 150.
    pub height: usize,
}

impl Default for CameraMount {
    fn default() -> Self {
        CameraMount {
            source: None,
            height_m: terrain_core::camera::CameraModel::THESIS_MOUNT_HEIGHT_M,
            tilt_deg: terrain_core::camera::CameraModel::THESIS_TILT_DEG,
            hfov_deg: terrain_core::camera::CameraModel::THESIS_HFOV_DEG,
            width: 200,
            height: 150,
        }
    }
}

impl CameraMount {
    /// The pinhole camera model of this mount (terrain-core's geometry).
    pub fn camera_model(&self) -> Result<terrain_core::camera::CameraModel> {
        terrain_core::camera::CameraModel::from_fov(
            self.width,
            self.height,
            self.hfov_deg.to_radians(),
            self.height_m,
            self.tilt_deg.to_radians(),
        )
        .map_err(|e| Error::Config(format!("camera: {e}")))
    }
}

/// The immobility detector's parameters: `[detector]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// `tau`: seconds between the frames compared (`tau_s`); default 5 (thesis Section 3.2.2).
    pub tau_s: f64,
    /// `alpha`: largest change of the average ground signature `A_g`, in grey levels, that still
    /// counts as no movement (`alpha`); default 2 (Appendix A: `Math.abs(PrevAvgGndSig -
    /// AvgGndSig) <= 2`).
    pub alpha: f64,
}

impl DetectorConfig {
    /// terrain-core's detector parameters with this `tau` and `alpha`, the others at their
    /// defaults.
    pub fn detector_params(&self) -> terrain_core::motion::DetectorParams {
        terrain_core::motion::DetectorParams {
            tau: self.tau_s,
            alpha: self.alpha,
            ..Default::default()
        }
    }
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            tau_s: 5.0,
            alpha: 2.0,
        }
    }
}

/// A whole rover configuration. See the [module docs](self).
#[derive(Debug, Clone, PartialEq)]
pub struct RoverConfig {
    /// `[servo]`.
    pub servo: ServoConfig,
    /// `[motor]`.
    pub motor: MotorConfig,
    /// `gait` (default `six-leg`).
    pub gait: GaitChoice,
    /// `[camera]`.
    pub camera: CameraMount,
    /// `[detector]`.
    pub detector: DetectorConfig,
    /// `[controller]`, with `drive_speed` from `[drive] speed`. Defaults:
    /// [`ReconfigParams::default`].
    pub controller: ReconfigParams,
}

impl RoverConfig {
    /// Parses and checks a configuration. A built-in gait is also checked against the servo
    /// limits; a gait file is checked when loaded ([`RoverConfig::load_gait`]).
    pub fn from_toml(text: &str) -> Result<Self> {
        let raw: RawConfig =
            toml::from_str(text).map_err(|e| Error::Config(format!("rover configuration: {e}")))?;
        let cfg = raw.into_config()?;
        if let GaitChoice::Builtin(b) = cfg.gait {
            b.load()?.validate(&cfg.servo.limits).map_err(|e| {
                Error::Config(format!("`gait` = \"{b}\" does not fit `servo.limits`: {e}"))
            })?;
        }
        Ok(cfg)
    }

    /// The gait: the built-in one, or the one parsed from `file_contents` (the text of the file
    /// named by [`GaitChoice::File`]), validated against the servo limits. Errors when a file gait
    /// has no contents given, or the gait is invalid.
    pub fn load_gait(&self, file_contents: Option<&str>) -> Result<Gait> {
        let gait = match (&self.gait, file_contents) {
            (GaitChoice::Builtin(b), _) => b.load()?,
            (GaitChoice::File(_), Some(text)) => Gait::from_toml(text)?,
            (GaitChoice::File(path), None) => {
                return Err(Error::Config(format!(
                    "`gait` = \"{path}\" is a file: read it and pass its contents"
                )));
            }
        };
        gait.validate(&self.servo.limits)?;
        Ok(gait)
    }

    /// The pose to send after connecting: `[servo.home]` if given, else the gait's initial pose.
    pub fn home_targets(&self, gait: &Gait) -> Result<Vec<ServoTarget>> {
        match &self.servo.home {
            Some(home) => Ok(home.clone()),
            None => gait.initial_targets(&self.servo.limits),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Raw (serde) forms, checked into the public types above.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    servo: RawServo,
    motor: RawMotor,
    #[serde(default)]
    drive: RawDrive,
    #[serde(default)]
    gait: Option<String>,
    #[serde(default)]
    camera: RawCamera,
    #[serde(default)]
    detector: RawDetector,
    #[serde(default)]
    controller: RawController,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawServo {
    kind: ServoKind,
    port: String,
    baud: u32,
    #[serde(default)]
    device: Option<u8>,
    limits: BTreeMap<String, toml::Value>,
    #[serde(default)]
    home: Option<BTreeMap<String, toml::Value>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMotor {
    kind: MotorKind,
    port: String,
    baud: u32,
    address: u8,
    serial_timeout_ms: u32,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawDrive {
    #[serde(default)]
    speed: Option<f32>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    #[serde(default)]
    source: Option<String>,
    #[serde(default)]
    height_m: Option<f64>,
    #[serde(default)]
    tilt_deg: Option<f64>,
    #[serde(default)]
    hfov_deg: Option<f64>,
    #[serde(default)]
    width: Option<usize>,
    #[serde(default)]
    height: Option<usize>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawDetector {
    #[serde(default)]
    tau_s: Option<f64>,
    #[serde(default)]
    alpha: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawController {
    #[serde(default)]
    stop_settle_s: Option<f64>,
    #[serde(default)]
    settle_s: Option<f64>,
    #[serde(default)]
    max_deployments: Option<u32>,
    #[serde(default)]
    leg_cycles_per_deployment: Option<u32>,
    #[serde(default)]
    drive_refresh_s: Option<f64>,
    #[serde(default)]
    confirm_stuck_s: Option<f64>,
    #[serde(default)]
    escalation_cycles: Option<u32>,
    #[serde(default)]
    restall_window_s: Option<f64>,
    #[serde(default)]
    restall_confirm_s: Option<f64>,
    #[serde(default)]
    mobility_confirm_s: Option<f64>,
}

fn field_err(field: &str, msg: impl fmt::Display) -> Error {
    Error::Config(format!("`{field}`: {msg}"))
}

fn check_port(field: &str, port: &str) -> Result<()> {
    if port.trim().is_empty() {
        return Err(field_err(field, "the serial port path is empty"));
    }
    Ok(())
}

fn check_baud(field: &str, device: impl fmt::Display, baud: u32, allowed: &[u32]) -> Result<()> {
    if allowed.contains(&baud) {
        Ok(())
    } else {
        Err(field_err(
            field,
            format!("{baud} is not a baud rate of the {device} (one of {allowed:?})"),
        ))
    }
}

/// A channel key: `"3"` or a range `"0-15"`.
fn parse_channels(field: &str, key: &str) -> Result<std::ops::RangeInclusive<u8>> {
    let num = |s: &str| -> Result<u8> {
        s.trim()
            .parse::<u8>()
            .ok()
            .filter(|&c| usize::from(c) < MAX_CHANNELS)
            .ok_or_else(|| {
                field_err(
                    &format!("{field}.{key}"),
                    format!(
                        "`{key}` is not a channel 0-{} or a range like \"0-15\"",
                        MAX_CHANNELS - 1
                    ),
                )
            })
    };
    match key.split_once('-') {
        Some((a, b)) => {
            let (a, b) = (num(a)?, num(b)?);
            if a > b {
                return Err(field_err(
                    &format!("{field}.{key}"),
                    "a channel range must go up (first-last)",
                ));
            }
            Ok(a..=b)
        }
        None => {
            let c = num(key)?;
            Ok(c..=c)
        }
    }
}

/// A pulse width in microseconds.
fn pulse(field: &str, value: &toml::Value) -> Result<u16> {
    value
        .as_integer()
        .and_then(|v| u16::try_from(v).ok())
        .ok_or_else(|| {
            field_err(
                field,
                format!("{value} is not a pulse width in microseconds (an integer 0-65535)"),
            )
        })
}

/// `[min_us, max_us]`.
fn limit_pair(field: &str, value: &toml::Value) -> Result<[u16; 2]> {
    let bad = || {
        field_err(
            field,
            format!("{value} is not a pair of pulse widths [min_us, max_us]"),
        )
    };
    match value.as_array().map(Vec::as_slice) {
        Some([a, b]) => Ok([pulse(field, a)?, pulse(field, b)?]),
        _ => Err(bad()),
    }
}

fn check_seconds(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(field_err(
            field,
            format!("{v} must be a finite number of seconds >= 0"),
        ))
    }
}

impl RawConfig {
    fn into_config(self) -> Result<RoverConfig> {
        let servo = self.servo.into_config()?;
        let motor = self.motor.into_config()?;
        let gait = match self.gait {
            None => GaitChoice::Builtin(BuiltinGait::SixLeg),
            Some(g) => match BuiltinGait::from_name(&g) {
                Some(b) => GaitChoice::Builtin(b),
                None if g.ends_with(".toml") => GaitChoice::File(g),
                None => {
                    let names: Vec<_> = BuiltinGait::ALL.iter().map(|b| b.name()).collect();
                    return Err(field_err(
                        "gait",
                        format!(
                            "\"{g}\" is neither a built-in gait ({}) nor a .toml file",
                            names.join(", ")
                        ),
                    ));
                }
            },
        };
        let camera = self.camera.into_config()?;
        let detector = self.detector.into_config()?;
        let controller = self.controller.into_config(self.drive)?;
        Ok(RoverConfig {
            servo,
            motor,
            gait,
            camera,
            detector,
            controller,
        })
    }
}

impl RawServo {
    fn into_config(self) -> Result<ServoConfig> {
        check_port("servo.port", &self.port)?;
        match self.kind {
            ServoKind::Ssc32 => {
                check_baud("servo.baud", self.kind, self.baud, &SSC32_BAUDS)?;
                if self.device.is_some() {
                    return Err(field_err(
                        "servo.device",
                        "only the Maestro has a device number",
                    ));
                }
            }
            ServoKind::Maestro => {
                let (lo, hi) = MAESTRO_BAUD_RANGE;
                if !(lo..=hi).contains(&self.baud) {
                    return Err(field_err(
                        "servo.baud",
                        format!("{} is outside the Maestro's {lo}-{hi}", self.baud),
                    ));
                }
                if let Some(d) = self.device.filter(|&d| d > 127) {
                    return Err(field_err(
                        "servo.device",
                        format!("{d} is not a Maestro device number (0-127)"),
                    ));
                }
            }
        }
        if self.limits.is_empty() {
            return Err(field_err("servo.limits", "no channel is enabled"));
        }
        let mut limits = ServoLimits::none();
        for (key, value) in &self.limits {
            let field = format!("servo.limits.{key}");
            let [min_us, max_us] = limit_pair(&field, value)?;
            let l = ChannelLimits::new(min_us, max_us).map_err(|e| field_err(&field, e))?;
            for ch in parse_channels("servo.limits", key)? {
                if limits.get(ch).is_some() {
                    return Err(field_err(
                        &field,
                        format!("channel {ch} is given limits twice"),
                    ));
                }
                limits.set(ch, l).map_err(|e| field_err(&field, e))?;
            }
        }
        let home = match self.home {
            None => None,
            Some(map) => {
                let mut targets = Vec::with_capacity(map.len());
                for (key, value) in &map {
                    let field = format!("servo.home.{key}");
                    let pulse_us = pulse(&field, value)?;
                    for channel in parse_channels("servo.home", key)? {
                        limits
                            .check(channel, pulse_us)
                            .map_err(|e| field_err(&field, e))?;
                        targets.push(ServoTarget { channel, pulse_us });
                    }
                }
                targets.sort_by_key(|t| t.channel);
                if targets.windows(2).any(|w| w[0].channel == w[1].channel) {
                    return Err(field_err("servo.home", "a channel is given twice"));
                }
                if targets.is_empty() {
                    return Err(field_err("servo.home", "the home pose is empty"));
                }
                Some(targets)
            }
        };
        Ok(ServoConfig {
            kind: self.kind,
            port: self.port,
            baud: self.baud,
            device: self.device,
            limits,
            home,
        })
    }
}

impl RawMotor {
    fn into_config(self) -> Result<MotorConfig> {
        check_port("motor.port", &self.port)?;
        let (bauds, max_timeout_ms): (&[u32], u32) = match self.kind {
            MotorKind::RoboClaw => (&ROBOCLAW_BAUDS, 25_500),
            MotorKind::Sabertooth => (&SABERTOOTH_BAUDS, 12_700),
        };
        check_baud("motor.baud", self.kind, self.baud, bauds)?;
        if !(128..=135).contains(&self.address) {
            return Err(field_err(
                "motor.address",
                format!(
                    "{} is not a {} address (128-135, i.e. 0x80-0x87)",
                    self.address, self.kind
                ),
            ));
        }
        let t = self.serial_timeout_ms;
        if t == 0 || !t.is_multiple_of(100) || t > max_timeout_ms {
            return Err(field_err(
                "motor.serial_timeout_ms",
                format!(
                    "{t} must be a multiple of 100 between 100 and {max_timeout_ms} for the {} \
                     (0 would disable its watchdog)",
                    self.kind
                ),
            ));
        }
        Ok(MotorConfig {
            kind: self.kind,
            port: self.port,
            baud: self.baud,
            address: self.address,
            serial_timeout: Duration::from_millis(u64::from(t)),
        })
    }
}

impl RawCamera {
    fn into_config(self) -> Result<CameraMount> {
        let d = CameraMount::default();
        let height_m = self.height_m.unwrap_or(d.height_m);
        if !(height_m.is_finite() && height_m > 0.0) {
            return Err(field_err(
                "camera.height_m",
                format!("{height_m} must be a finite height > 0 metres"),
            ));
        }
        let tilt_deg = self.tilt_deg.unwrap_or(d.tilt_deg);
        if !(tilt_deg > 0.0 && tilt_deg < 90.0) {
            return Err(field_err(
                "camera.tilt_deg",
                format!("{tilt_deg} must be a downward tilt in (0, 90) degrees"),
            ));
        }
        let hfov_deg = self.hfov_deg.unwrap_or(d.hfov_deg);
        if !(hfov_deg > 0.0 && hfov_deg < 180.0) {
            return Err(field_err(
                "camera.hfov_deg",
                format!("{hfov_deg} must be a field of view in (0, 180) degrees"),
            ));
        }
        let width = self.width.unwrap_or(d.width);
        if width == 0 {
            return Err(field_err("camera.width", "must be at least 1 pixel"));
        }
        let height = self.height.unwrap_or(d.height);
        if height == 0 {
            return Err(field_err("camera.height", "must be at least 1 pixel"));
        }
        if let Some(s) = self.source.as_deref().filter(|s| s.trim().is_empty()) {
            return Err(field_err(
                "camera.source",
                format!("\"{s}\" is empty: leave it out for the default camera"),
            ));
        }
        Ok(CameraMount {
            source: self.source,
            height_m,
            tilt_deg,
            hfov_deg,
            width,
            height,
        })
    }
}

impl RawDetector {
    fn into_config(self) -> Result<DetectorConfig> {
        let d = DetectorConfig::default();
        let tau_s = self.tau_s.unwrap_or(d.tau_s);
        if !(tau_s.is_finite() && tau_s > 0.0) {
            return Err(field_err(
                "detector.tau_s",
                format!("{tau_s} must be a finite number of seconds > 0"),
            ));
        }
        let alpha = self.alpha.unwrap_or(d.alpha);
        if !(alpha.is_finite() && (0.0..=255.0).contains(&alpha)) {
            return Err(field_err(
                "detector.alpha",
                format!("{alpha} must be a grey-level difference in [0, 255]"),
            ));
        }
        Ok(DetectorConfig { tau_s, alpha })
    }
}

impl RawController {
    fn into_config(self, drive: RawDrive) -> Result<ReconfigParams> {
        let d = ReconfigParams::default();
        let drive_speed = drive.speed.unwrap_or(d.drive_speed);
        if !(drive_speed.is_finite() && drive_speed != 0.0 && (-1.0..=1.0).contains(&drive_speed)) {
            return Err(field_err(
                "drive.speed",
                format!("{drive_speed} must be a non-zero duty in [-1, 1]"),
            ));
        }
        let max_deployments = self.max_deployments.unwrap_or(d.max_deployments);
        if max_deployments == 0 {
            return Err(field_err(
                "controller.max_deployments",
                "must be at least 1",
            ));
        }
        let cycles = self
            .leg_cycles_per_deployment
            .unwrap_or(d.leg_cycles_per_deployment);
        if cycles == 0 {
            return Err(field_err(
                "controller.leg_cycles_per_deployment",
                "must be at least 1",
            ));
        }
        let params = ReconfigParams {
            drive_speed,
            stop_settle_s: check_seconds(
                "controller.stop_settle_s",
                self.stop_settle_s.unwrap_or(d.stop_settle_s),
            )?,
            settle_s: check_seconds("controller.settle_s", self.settle_s.unwrap_or(d.settle_s))?,
            max_deployments,
            leg_cycles_per_deployment: cycles,
            drive_refresh_s: check_seconds(
                "controller.drive_refresh_s",
                self.drive_refresh_s.unwrap_or(d.drive_refresh_s),
            )?,
            confirm_stuck_s: check_seconds(
                "controller.confirm_stuck_s",
                self.confirm_stuck_s.unwrap_or(d.confirm_stuck_s),
            )?,
            escalation_cycles: self.escalation_cycles.unwrap_or(d.escalation_cycles),
            restall_window_s: check_seconds(
                "controller.restall_window_s",
                self.restall_window_s.unwrap_or(d.restall_window_s),
            )?,
            restall_confirm_s: check_seconds(
                "controller.restall_confirm_s",
                self.restall_confirm_s.unwrap_or(d.restall_confirm_s),
            )?,
            mobility_confirm_s: check_seconds(
                "controller.mobility_confirm_s",
                self.mobility_confirm_s.unwrap_or(d.mobility_confirm_s),
            )?,
        };
        params.validate()?;
        Ok(params)
    }
}
