//! The servo and motor controllers of rover-hal, opened by port path and baud like pyserial,
//! and usable as context managers.
//!
//! Each device object holds its driver in a `DeviceCell` (a `Mutex<Option<..>>`): every call
//! releases the GIL and then takes the lock, so two Python threads may share a device (their
//! commands are serialised), and `close()` drops the driver (the motor drivers stop their
//! motors when dropped). Leaving a `with` block stops the motors (motor controllers) or leaves
//! the servos where they are (servo controllers), then closes the port. The classes are
//! declared by one macro, `device_class!`, so the methods a servo (or motor) controller
//! shares are written once.

use crate::errors::{Kind, config_err, guard, hal_err, new_err};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rover_hal::limits::{ChannelLimits, ServoLimits};
use rover_hal::motor::MotorController;
use rover_hal::motor::roboclaw::{RoboClaw, RoboClawConfig};
use rover_hal::motor::sabertooth::{Sabertooth, SabertoothConfig};
use rover_hal::servo::maestro::{Framing, Maestro, MaestroConfig};
use rover_hal::servo::ssc32::{Ssc32, Ssc32Config};
use rover_hal::servo::{ServoController, ServoTarget};
use serialport::TTYPort;
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::time::Duration;

/// Locks `m`, ignoring poisoning (a panic in another call is already reported to its caller).
pub fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Runs `f` on the open device in `cell` with the GIL released, mapping rover-hal errors;
/// a closed device raises `DeviceError`.
fn with_device<D: Send, T: Send>(
    py: Python<'_>,
    cell: &Mutex<Option<D>>,
    what: &str,
    f: impl FnOnce(&mut D) -> rover_hal::Result<T> + Send,
) -> PyResult<T> {
    guard(|| {
        let r = py.detach(|| {
            let mut g = lock(cell);
            g.as_mut().map(f)
        });
        match r {
            None => Err(new_err(
                py,
                Kind::Device,
                format!("{what} is closed: open a new one"),
            )),
            Some(r) => r.map_err(|e| hal_err(py, e)),
        }
    })
}

/// A duration in seconds from Python: finite and >= 0.
pub fn duration(py: Python<'_>, name: &str, seconds: f64) -> PyResult<Duration> {
    Duration::try_from_secs_f64(seconds).map_err(|_| {
        config_err(
            py,
            format!("{name} must be a finite number of seconds >= 0, got {seconds}"),
        )
    })
}

/// A channel number from Python.
fn channel(py: Python<'_>, v: i64) -> PyResult<u8> {
    u8::try_from(v).map_err(|_| config_err(py, format!("channel must be in 0..=255, got {v}")))
}

/// A pulse width in microseconds from Python.
fn pulse(py: Python<'_>, v: i64) -> PyResult<u16> {
    u16::try_from(v).map_err(|_| config_err(py, format!("pulse must be in 0..=65535 us, got {v}")))
}

/// Servo targets from `{channel: pulse_us}` or `[(channel, pulse_us), ...]`.
pub fn targets(obj: &Bound<'_, PyAny>) -> PyResult<Vec<ServoTarget>> {
    let py = obj.py();
    let pairs: Vec<(i64, i64)> = if let Ok(d) = obj.cast::<PyDict>() {
        d.iter()
            .map(|(k, v)| Ok((k.extract()?, v.extract()?)))
            .collect::<PyResult<_>>()?
    } else {
        obj.try_iter()
            .map_err(|_| {
                config_err(
                    py,
                    "targets must be a dict {channel: pulse_us} or a list of (channel, pulse_us)",
                )
            })?
            .map(|item| item?.extract::<(i64, i64)>())
            .collect::<PyResult<_>>()
            .map_err(|e| {
                config_err(
                    py,
                    format!("targets must be (channel, pulse_us) pairs of integers: {e}"),
                )
            })?
    };
    pairs
        .into_iter()
        .map(|(c, p)| {
            Ok(ServoTarget {
                channel: channel(py, c)?,
                pulse_us: pulse(py, p)?,
            })
        })
        .collect()
}

/// Channel numbers from a Python iterable.
fn channels(obj: &Bound<'_, PyAny>) -> PyResult<Vec<u8>> {
    let py = obj.py();
    let vs: Vec<i64> = obj
        .try_iter()
        .map_err(|_| config_err(py, "channels must be an iterable of integers"))?
        .map(|c| c?.extract::<i64>())
        .collect::<PyResult<_>>()?;
    vs.into_iter().map(|c| channel(py, c)).collect()
}

/// Servo limits from `{channel: (min_us, max_us)}`; None: the full 500-2500 us range on
/// channels `0..n`.
pub fn servo_limits(
    py: Python<'_>,
    limits: Option<&Bound<'_, PyAny>>,
    n: u8,
) -> PyResult<ServoLimits> {
    let Some(obj) = limits else {
        return ServoLimits::uniform(n as usize, ChannelLimits::FULL).map_err(|e| hal_err(py, e));
    };
    let d = obj
        .cast::<PyDict>()
        .map_err(|_| config_err(py, "limits must be a dict {channel: (min_us, max_us)}"))?;
    let mut out = ServoLimits::none();
    for (k, v) in d.iter() {
        let c = channel(py, k.extract()?)?;
        let (lo, hi): (i64, i64) = v.extract().map_err(|_| {
            config_err(
                py,
                format!("limits of channel {c} must be a (min_us, max_us) pair of integers"),
            )
        })?;
        let l = ChannelLimits::new(pulse(py, lo)?, pulse(py, hi)?).map_err(|e| hal_err(py, e))?;
        out.set(c, l).map_err(|e| hal_err(py, e))?;
    }
    Ok(out)
}

/// `{channel: (min_us, max_us)}` of `limits`.
pub fn limits_dict<'py>(py: Python<'py>, limits: &ServoLimits) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (c, l) in limits.channels() {
        d.set_item(c, (l.min_us, l.max_us))?;
    }
    Ok(d)
}

/// What every device object holds: its driver behind a lock (`None` once closed), the class
/// name and the port path. The `#[pymethods]` that `device_class!` generates call into it.
struct DeviceCell<D> {
    inner: Mutex<Option<D>>,
    name: &'static str,
    port: String,
}

impl<D: Send> DeviceCell<D> {
    /// Opens the driver with `open(port)`, the GIL released; `name` is the Python class name.
    fn open(
        py: Python<'_>,
        name: &'static str,
        port: String,
        open: impl FnOnce(&str) -> rover_hal::Result<D> + Send,
    ) -> PyResult<Self> {
        let dev = py.detach(|| open(&port)).map_err(|e| hal_err(py, e))?;
        Ok(DeviceCell {
            inner: Mutex::new(Some(dev)),
            name,
            port,
        })
    }

    /// `"<class> on <port>"`, as error messages name the device.
    fn what(&self) -> String {
        format!("{} on {}", self.name, self.port)
    }

    /// Runs `f` on the open driver with the GIL released ([`with_device`]).
    fn with<T: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut D) -> rover_hal::Result<T> + Send,
    ) -> PyResult<T> {
        with_device(py, &self.inner, &self.what(), f)
    }

    /// Runs `f` on the open driver, the GIL held (for building Python objects from it).
    fn peek<T>(&self, py: Python<'_>, f: impl FnOnce(&D) -> PyResult<T>) -> PyResult<T> {
        match lock(&self.inner).as_ref() {
            Some(d) => f(d),
            None => Err(new_err(
                py,
                Kind::Device,
                format!("{} is closed", self.what()),
            )),
        }
    }

    /// Whether the driver has been closed.
    fn closed(&self) -> bool {
        lock(&self.inner).is_none()
    }

    /// Drops the driver (a motor driver stops its motors), the GIL released. Idempotent.
    fn close(&self, py: Python<'_>) {
        py.detach(|| {
            // Taken under the lock, dropped after it is released.
            let dev = lock(&self.inner).take();
            drop(dev);
        });
    }

    /// `<class>(port="...")`, with `, closed` once closed.
    fn repr(&self) -> String {
        format!(
            "{}(port={:?}{})",
            self.name,
            self.port,
            if self.closed() { ", closed" } else { "" }
        )
    }
}

/// Declares one device class: the `#[pyclass]` holding a [`DeviceCell`] of the driver, and
/// its one `#[pymethods]` block (pyo3 allows one without its `multiple-pymethods` feature):
/// the class's own methods given in braces, the methods of its kind, and what every device has
/// (`port`, `closed`, `close`, the context manager, `repr`).
///
/// - `servo`: `group_move`, `is_moving`, `positions`, `relax`, `send_home_pose`, `limits`;
///   leaving a `with` block closes the port and leaves the servos where they are. The class
///   writes its own `#[new]`, which builds the cell with `Self::open`.
/// - `motor`: `set_duty`, `set_speed`, `stop`, `encoders`, `speeds`, `battery_volts`;
///   leaving a `with` block stops the motors, then closes the port. The constructor
///   `(port, baud, address, timeout_s = 1.0)` is generated from `new(Config, baud = default,
///   address = default, addresses = "range in messages")`: `Config` has `address` and
///   `serial_timeout` fields and a `Default`.
macro_rules! device_class {
    (
        $(#[$doc:meta])*
        servo $ty:ident = $name:literal ($driver:ty) { $($own:tt)* }
    ) => {
        device_class!(@class $(#[$doc])* $ty = $name ($driver) {
            $($own)*

            /// Moves all `targets` (`{channel: pulse_us}` or `[(channel, pulse_us), ...]`)
            /// together, arriving after `duration_s` seconds (0: as fast as possible). One
            /// target outside its limits: nothing is sent, `ConfigError` names the channel.
            #[pyo3(signature = (targets, duration_s = 0.0))]
            fn group_move(
                &self,
                py: Python<'_>,
                targets: &Bound<'_, PyAny>,
                duration_s: f64,
            ) -> PyResult<()> {
                let t = self::targets(targets)?;
                let d = duration(py, "duration_s", duration_s)?;
                self.dev.with(py, |dev| dev.group_move(&t, d))
            }

            /// Whether any servo is still moving.
            fn is_moving(&self, py: Python<'_>) -> PyResult<bool> {
                self.dev.with(py, |dev| dev.is_moving())
            }

            /// Current pulse widths (us) of `channels`.
            fn positions(&self, py: Python<'_>, channels: &Bound<'_, PyAny>) -> PyResult<Vec<u16>> {
                let c = self::channels(channels)?;
                self.dev.with(py, |dev| dev.positions(&c))
            }

            /// Turns the pulses of `channels` off (the servos go limp).
            fn relax(&self, py: Python<'_>, channels: &Bound<'_, PyAny>) -> PyResult<()> {
                let c = self::channels(channels)?;
                self.dev.with(py, |dev| dev.relax(&c))
            }

            /// Sends the home pose now (untimed).
            fn send_home_pose(&self, py: Python<'_>) -> PyResult<()> {
                self.dev.with(py, |dev| dev.send_home_pose())
            }

            /// The limits enforced, `{channel: (min_us, max_us)}`.
            #[getter]
            fn limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                self.dev.peek(py, |dev| limits_dict(py, dev.limits()))
            }

            /// Closes the port (the servos keep their last pulses). Idempotent.
            fn close(&self, py: Python<'_>) {
                self.dev.close(py);
            }

            /// Closes the port, leaving the servos where they are.
            #[pyo3(signature = (_exc_type = None, _exc = None, _tb = None))]
            fn __exit__(
                &self,
                py: Python<'_>,
                _exc_type: Option<&Bound<'_, PyAny>>,
                _exc: Option<&Bound<'_, PyAny>>,
                _tb: Option<&Bound<'_, PyAny>>,
            ) -> bool {
                self.close(py);
                false
            }
        });
    };
    (
        $(#[$doc:meta])*
        motor $ty:ident = $name:literal ($driver:ty)
        $(#[$new_doc:meta])*
        new($config:ident, baud = $baud:tt, address = $address:tt, addresses = $range:literal)
        { $($own:tt)* }
    ) => {
        device_class!(@class $(#[$doc])* $ty = $name ($driver) {
            $($own)*

            $(#[$new_doc])*
            #[new]
            #[pyo3(signature = (port, baud = $baud, address = $address, timeout_s = 1.0))]
            fn py_new(
                py: Python<'_>,
                port: String,
                baud: u32,
                address: i64,
                timeout_s: f64,
            ) -> PyResult<Self> {
                guard(|| {
                    let address = u8::try_from(address).map_err(|_| {
                        config_err(py, format!("address must be in {}, got {address}", $range))
                    })?;
                    let config = $config {
                        address,
                        serial_timeout: duration(py, "timeout_s", timeout_s)?,
                        ..$config::default()
                    };
                    Self::open(py, port, move |path| <$driver>::open(path, baud, config))
                })
            }

            /// Sets the signed duty of each side, `left` and `right`, in [-1, 1] (anything else,
            /// or NaN, is refused).
            fn set_duty(&self, py: Python<'_>, left: f32, right: f32) -> PyResult<()> {
                self.dev.with(py, |d| d.set_duty(left, right))
            }

            /// Sets the signed speed of each side, `left` and `right`, in encoder counts per
            /// second.
            fn set_speed(&self, py: Python<'_>, left: i32, right: i32) -> PyResult<()> {
                self.dev.with(py, |d| d.set_speed(left, right))
            }

            /// Stops both motors.
            fn stop(&self, py: Python<'_>) -> PyResult<()> {
                self.dev.with(py, |d| d.stop())
            }

            /// Encoder counts `(left, right)`.
            fn encoders(&self, py: Python<'_>) -> PyResult<(i64, i64)> {
                self.dev.with(py, |d| d.encoders().map(|e| (e.left, e.right)))
            }

            /// Measured speeds `(left, right)` in counts per second.
            fn speeds(&self, py: Python<'_>) -> PyResult<(i32, i32)> {
                self.dev.with(py, |d| d.speeds().map(|s| (s.left, s.right)))
            }

            /// Main battery voltage in volts.
            fn battery_volts(&self, py: Python<'_>) -> PyResult<f32> {
                self.dev.with(py, |d| d.battery_volts())
            }

            /// Stops the motors (best effort) and closes the port. Idempotent.
            fn close(&self, py: Python<'_>) {
                // Dropping the driver stops the motors.
                self.dev.close(py);
            }

            /// Stops the motors and closes the port. A failing stop is raised unless an
            /// exception is already propagating.
            #[pyo3(signature = (exc_type = None, _exc = None, _tb = None))]
            fn __exit__(
                &self,
                py: Python<'_>,
                exc_type: Option<&Bound<'_, PyAny>>,
                _exc: Option<&Bound<'_, PyAny>>,
                _tb: Option<&Bound<'_, PyAny>>,
            ) -> PyResult<bool> {
                let stopped = if self.closed() { Ok(()) } else { self.stop(py) };
                self.close(py);
                match stopped {
                    Err(e) if exc_type.is_none_or(|t| t.is_none()) => Err(e),
                    _ => Ok(false),
                }
            }
        });
    };
    (
        @class $(#[$doc:meta])* $ty:ident = $name:literal ($driver:ty) { $($methods:tt)* }
    ) => {
        $(#[$doc])*
        #[pyclass(frozen, module = "wheelleg._native", name = $name)]
        pub struct $ty {
            dev: DeviceCell<$driver>,
        }

        impl $ty {
            /// Opens the driver with `open(port)`, the GIL released.
            fn open(
                py: Python<'_>,
                port: String,
                open: impl FnOnce(&str) -> rover_hal::Result<$driver> + Send,
            ) -> PyResult<Self> {
                Ok($ty {
                    dev: DeviceCell::open(py, $name, port, open)?,
                })
            }
        }

        #[pymethods]
        impl $ty {
            $($methods)*

            /// The port path.
            #[getter]
            fn port(&self) -> &str {
                &self.dev.port
            }

            /// Whether the port is closed.
            #[getter]
            fn closed(&self) -> bool {
                self.dev.closed()
            }

            fn __enter__(slf: Py<Self>) -> Py<Self> {
                slf
            }

            fn __repr__(&self) -> String {
                self.dev.repr()
            }
        }
    };
}

device_class! {
    /// A Lynxmotion SSC-32 servo controller on a serial port.
    ///
    /// Opens the SSC-32 at `port` (e.g. `"/dev/ttyUSB0"`) at `baud` (its jumpers: 2400, 9600,
    /// 38400 or 115200). `limits`: `{channel: (min_us, max_us)}` (None: 500-2500 us on all 32
    /// channels; a channel missing from a dict is disabled). `home`: the known pose,
    /// `{channel: pulse_us}`. Raises `DeviceError` if the port cannot be opened.
    ///
    /// Every target is checked against `limits` before anything is sent. The board ignores the
    /// move time on a channel's first command, so a timed move to a channel with no known
    /// position is preceded by the `home` pose (untimed), or refused when `home` does not cover
    /// it: send a first untimed move (`duration_s=0`) or give `home`. The board reports
    /// `positions` in steps of 10 us.
    servo PySsc32 = "Ssc32" (Ssc32<TTYPort>) {
        /// Opens the SSC-32 (its parameters are described in the class's doc comment: pyo3
        /// drops this one).
        #[new]
        #[pyo3(signature = (port, baud = 9600, limits = None, *, home = None))]
        fn py_new(
            py: Python<'_>,
            port: String,
            baud: u32,
            limits: Option<&Bound<'_, PyAny>>,
            home: Option<&Bound<'_, PyAny>>,
        ) -> PyResult<Self> {
            guard(|| {
                let limits = servo_limits(py, limits, rover_hal::servo::ssc32::CHANNELS)?;
                let home = home.map(targets).transpose()?.unwrap_or_default();
                let config = Ssc32Config::new(limits, home);
                Self::open(py, port, move |path| Ssc32::open(path, baud, config))
            })
        }

        /// The board's firmware version text.
        fn version(&self, py: Python<'_>) -> PyResult<String> {
            self.dev.with(py, |dev| dev.version())
        }
    }
}

device_class! {
    /// A Pololu Maestro servo controller on a serial port (its USB command port or TTL serial).
    ///
    /// Opens the Maestro at `port` at `baud`. `protocol`: `"compact"` (default) or `"pololu"`
    /// (addressed to `device`, its device number, 0-127: needed when several devices share a
    /// line); `crc`: as set in the device's serial settings. `limits`:
    /// `{channel: (min_us, max_us)}` (None: 500-2500 us on all 24 channels; a channel missing
    /// from a dict is disabled); `home`: the known pose, `{channel: pulse_us}`;
    /// `multiple_targets`: send a group move as one "set multiple targets" command (False: one
    /// "set target" per channel, for the Micro Maestro 6, which lacks it). Raises
    /// `DeviceError` if the port cannot be opened.
    ///
    /// A group move over a duration gives every channel the speed that makes them all arrive
    /// together.
    servo PyMaestro = "Maestro" (Maestro<TTYPort>) {
        /// Opens the Maestro (its parameters are described in the class's doc comment: pyo3
        /// drops this one).
        #[new]
        #[pyo3(signature = (
            port, baud = 9600, device = 12, crc = false, limits = None, *, protocol = "compact",
            home = None, multiple_targets = true
        ))]
        #[allow(clippy::too_many_arguments)]
        fn py_new(
            py: Python<'_>,
            port: String,
            baud: u32,
            device: i64,
            crc: bool,
            limits: Option<&Bound<'_, PyAny>>,
            protocol: &str,
            home: Option<&Bound<'_, PyAny>>,
            multiple_targets: bool,
        ) -> PyResult<Self> {
            guard(|| {
                let device = u8::try_from(device)
                    .ok()
                    .filter(|d| *d <= 127)
                    .ok_or_else(|| {
                        config_err(py, format!("device must be in 0..=127, got {device}"))
                    })?;
                let framing = match protocol {
                    "compact" => Framing::COMPACT,
                    "pololu" => Framing::pololu(device),
                    other => {
                        return Err(config_err(
                            py,
                            format!("protocol must be \"compact\" or \"pololu\", got {other:?}"),
                        ));
                    }
                };
                let framing = if crc { framing.with_crc() } else { framing };
                let limits = servo_limits(py, limits, rover_hal::servo::maestro::CHANNELS)?;
                let home = home.map(targets).transpose()?.unwrap_or_default();
                let mut config = MaestroConfig::new(limits, home);
                config.framing = framing;
                config.multiple_targets = multiple_targets;
                Self::open(py, port, move |path| Maestro::open(path, baud, config))
            })
        }

        /// The device's error register (0: no error), read and cleared.
        fn errors(&self, py: Python<'_>) -> PyResult<u16> {
            self.dev.with(py, |dev| dev.errors())
        }
    }
}

device_class! {
    /// A Basicmicro RoboClaw motor controller (packet serial) on a serial port. Writes are
    /// acknowledged, reads CRC-checked; the device's own serial timeout (`timeout_s`) stops the
    /// motors if the host goes quiet.
    ///
    /// Opens the RoboClaw at `port` at `baud` (as set on the board), packet serial `address`
    /// 0x80-0x87, and arms its serial timeout of `timeout_s` seconds (0 disables it: not
    /// recommended). Raises `DeviceError` if the port cannot be opened or the board does not
    /// answer.
    motor PyRoboClaw = "RoboClaw" (RoboClaw<TTYPort>)
    /// Opens the RoboClaw (its parameters are described in the class's doc comment: pyo3 drops
    /// this one).
    new(RoboClawConfig, baud = 38400, address = 0x80, addresses = "0x80..=0x87")
    {
        /// The firmware version text.
        fn firmware_version(&self, py: Python<'_>) -> PyResult<String> {
            self.dev.with(py, |d| d.firmware_version())
        }
    }
}

device_class! {
    /// A Dimension Engineering Sabertooth motor driver (packetized serial) on a serial port.
    /// Receive-only: `set_speed`, `encoders`, `speeds` and `battery_volts` raise `DeviceError`.
    ///
    /// Opens the Sabertooth at `port` at `baud` (2400, 9600, 19200 or 38400), packetized
    /// serial `address` 128-135 (its DIP switches), sends the autobaud byte and arms its serial
    /// timeout of `timeout_s` seconds (0 disables it). Raises `DeviceError` if the port cannot
    /// be opened.
    motor PySabertooth = "Sabertooth" (Sabertooth<TTYPort>)
    /// Opens the Sabertooth (its parameters are described in the class's doc comment: pyo3
    /// drops this one).

    new(SabertoothConfig, baud = 9600, address = 128, addresses = "128..=135")
    {}
}

/// Adds this module's classes (and the `emulator` submodule) to `m`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySsc32>()?;
    m.add_class::<PyMaestro>()?;
    m.add_class::<PyRoboClaw>()?;
    m.add_class::<PySabertooth>()?;
    crate::emulators::register(m)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{class_name, message, with_py};

    #[test]
    fn targets_from_a_dict_or_pairs() {
        with_py(|py| {
            let d = py.eval(c"{3: 1500, 0: 1000}", None, None).unwrap();
            let t = targets(&d).unwrap();
            assert_eq!(
                t,
                vec![
                    ServoTarget {
                        channel: 3,
                        pulse_us: 1500
                    },
                    ServoTarget {
                        channel: 0,
                        pulse_us: 1000
                    }
                ]
            );
            let l = py.eval(c"[(1, 2000), (2, 900)]", None, None).unwrap();
            assert_eq!(
                targets(&l).unwrap()[1],
                ServoTarget {
                    channel: 2,
                    pulse_us: 900
                }
            );
            for bad in [
                c"{300: 1500}",
                c"[(0, -1)]",
                c"[(0, 70000)]",
                c"5",
                c"[(0,)]",
            ] {
                let obj = py.eval(bad, None, None).unwrap();
                let e = targets(&obj).unwrap_err();
                assert!(
                    e.is_instance_of::<pyo3::exceptions::PyValueError>(py)
                        || e.is_instance_of::<pyo3::exceptions::PyTypeError>(py),
                    "{bad:?}: {}",
                    message(py, &e)
                );
            }
            let e = targets(&py.eval(c"{300: 1500}", None, None).unwrap()).unwrap_err();
            assert_eq!(class_name(py, &e), "ConfigError");
            assert!(message(py, &e).contains("300"));
        });
    }

    #[test]
    fn servo_limits_default_and_from_a_dict() {
        with_py(|py| {
            let all = servo_limits(py, None, 24).unwrap();
            assert_eq!(all.channels().count(), 24);
            assert_eq!(all.get(23), Some(ChannelLimits::FULL));
            assert_eq!(all.get(24), None);
            let d = py.eval(c"{2: (1000, 2000)}", None, None).unwrap();
            let l = servo_limits(py, Some(&d), 32).unwrap();
            assert_eq!(l.channels().count(), 1);
            assert_eq!(
                l.get(2),
                Some(ChannelLimits {
                    min_us: 1000,
                    max_us: 2000
                })
            );
            for bad in [
                c"{2: (2000, 1000)}",
                c"{2: (100, 2000)}",
                c"[(2, 1000)]",
                c"{40: (1000, 2000)}",
            ] {
                let obj = py.eval(bad, None, None).unwrap();
                let e = servo_limits(py, Some(&obj), 32).unwrap_err();
                assert_eq!(class_name(py, &e), "ConfigError", "{bad:?}");
            }
            let back = limits_dict(py, &l).unwrap();
            assert_eq!(back.len(), 1);
        });
    }

    #[test]
    fn durations_must_be_finite_and_non_negative() {
        with_py(|py| {
            assert_eq!(duration(py, "d", 0.25).unwrap(), Duration::from_millis(250));
            assert_eq!(duration(py, "d", 0.0).unwrap(), Duration::ZERO);
            for bad in [-0.5, f64::NAN, f64::INFINITY] {
                let e = duration(py, "duration_s", bad).unwrap_err();
                assert_eq!(class_name(py, &e), "ConfigError");
                assert!(message(py, &e).contains("duration_s"));
            }
        });
    }

    #[test]
    fn a_closed_device_raises_device_error() {
        with_py(|py| {
            let cell: Mutex<Option<u8>> = Mutex::new(None);
            let e = with_device(py, &cell, "Ssc32 on /dev/x", |_| Ok(())).unwrap_err();
            assert_eq!(class_name(py, &e), "DeviceError");
            assert!(message(py, &e).contains("closed"));
            let open: Mutex<Option<u8>> = Mutex::new(Some(4));
            assert_eq!(with_device(py, &open, "d", |v| Ok(*v + 1)).unwrap(), 5);
            let e = with_device(py, &open, "d", |_| -> rover_hal::Result<()> {
                Err(rover_hal::Error::Config("no".into()))
            })
            .unwrap_err();
            assert_eq!(class_name(py, &e), "ConfigError");
        });
    }
}
