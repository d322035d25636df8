//! `wheelleg._native.emulator`: rover-hal's device emulators, each answering on a
//! pseudo-terminal whose path (`.port`) the device classes open like a real serial port.

use crate::devices::{duration, lock};
use crate::errors::{Kind, config_err, guard, new_err};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use rover_hal::emulator::maestro::{MaestroModel, MaestroModelConfig};
use rover_hal::emulator::roboclaw::{DriveMode, RoboClawModel};
use rover_hal::emulator::sabertooth::SabertoothModel;
use rover_hal::emulator::ssc32::Ssc32Model;
use rover_hal::emulator::{DeviceModel, Emulator, EmulatorStats, Fault};
use std::sync::Mutex;

/// A fault from its Python name and arguments.
fn fault(
    py: Python<'_>,
    name: &str,
    count: u32,
    delay_s: f64,
    data: Option<&Bound<'_, PyBytes>>,
) -> PyResult<Fault> {
    Ok(match name {
        "drop" => Fault::DropReplies(count),
        "corrupt" => Fault::CorruptChecksum(count),
        "late" => Fault::Late {
            replies: count,
            by: duration(py, "delay_s", delay_s)?,
        },
        "partial" => Fault::Partial(count),
        "garbage" => Fault::Garbage(
            data.map(|b| b.as_bytes().to_vec())
                .unwrap_or_else(|| vec![0x55, 0xAA, 0x00]),
        ),
        "disconnect" => Fault::Disconnect,
        other => {
            return Err(config_err(
                py,
                format!(
                    "fault must be one of \"drop\", \"corrupt\", \"late\", \"partial\", \
                     \"garbage\", \"disconnect\", got {other:?}"
                ),
            ));
        }
    })
}

/// The emulator thread's counters as a dict.
fn stats_dict<'py>(py: Python<'py>, s: &EmulatorStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("bytes_received", s.bytes_received)?;
    d.set_item("replies_produced", s.replies_produced)?;
    d.set_item("bytes_sent", s.bytes_sent)?;
    d.set_item("faulted_replies", s.faulted_replies)?;
    d.set_item("disconnected", s.disconnected)?;
    Ok(d)
}

/// Runs `f` on the running emulator in `cell`, or raises `DeviceError` when it is closed.
fn with_emulator<M: DeviceModel, T>(
    py: Python<'_>,
    cell: &Mutex<Option<Emulator<M>>>,
    f: impl FnOnce(&Emulator<M>) -> PyResult<T>,
) -> PyResult<T> {
    guard(|| {
        let g = lock(cell);
        match g.as_ref() {
            Some(e) => f(e),
            None => Err(new_err(py, Kind::Device, "the emulator is closed")),
        }
    })
}

/// The methods every emulator class has, and its `state()` built by `$state`.
macro_rules! emulator_methods {
    ($ty:ident, $model:ty, $name:literal, $state:path, { $($extra:tt)* }) => {
        #[pymethods]
        impl $ty {
            $($extra)*

            /// The pseudo-terminal path to open, like a real serial device.
            #[getter]
            fn port(&self, py: Python<'_>) -> PyResult<String> {
                with_emulator(py, &self.inner, |e| Ok(e.port_name().to_owned()))
            }

            /// The device's state now, a dict (see the class docstring).
            fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                with_emulator(py, &self.inner, |e| e.with_model(|m: &mut $model| $state(py, m)))
            }

            /// Appends the `fault` to the plan: `"drop"` (the next `count` replies are not sent),
            /// `"corrupt"` (their checksum is wrong), `"late"` (sent `delay_s` late),
            /// `"partial"` (cut in half), `"garbage"` (the next reply replaced by `data`),
            /// `"disconnect"` (the device is unplugged).
            #[pyo3(signature = (fault, count = 1, delay_s = 0.0, data = None))]
            fn inject(
                &self,
                py: Python<'_>,
                fault: &str,
                count: u32,
                delay_s: f64,
                data: Option<&Bound<'_, PyBytes>>,
            ) -> PyResult<()> {
                let f = self::fault(py, fault, count, delay_s, data)?;
                with_emulator(py, &self.inner, |e| {
                    e.inject(f);
                    Ok(())
                })
            }

            /// Removes every pending fault.
            fn clear_faults(&self, py: Python<'_>) -> PyResult<()> {
                with_emulator(py, &self.inner, |e| {
                    e.clear_faults();
                    Ok(())
                })
            }

            /// Unplugs the device now and waits until the port is closed.
            fn disconnect(&self, py: Python<'_>) -> PyResult<()> {
                py.detach(|| {
                    let mut g = lock(&self.inner);
                    g.as_mut().map(|e| e.disconnect())
                })
                .ok_or_else(|| new_err(py, Kind::Device, "the emulator is closed"))
            }

            /// The emulator thread's counters: `bytes_received`, `replies_produced`,
            /// `bytes_sent`, `faulted_replies`, `disconnected`.
            fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                with_emulator(py, &self.inner, |e| stats_dict(py, &e.stats()))
            }

            /// Whether the device is still connected.
            #[getter]
            fn connected(&self) -> bool {
                lock(&self.inner).as_ref().is_some_and(|e| e.is_connected())
            }

            /// Stops the emulator thread and closes the pseudo-terminal. Idempotent.
            fn close(&self, py: Python<'_>) {
                let e = py.detach(|| lock(&self.inner).take());
                py.detach(move || drop(e));
            }

            fn __enter__(slf: Py<Self>) -> Py<Self> {
                slf
            }

            /// Closes the emulator.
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

            fn __repr__(&self) -> String {
                match lock(&self.inner).as_ref() {
                    Some(e) => format!("{}(port={:?})", $name, e.port_name()),
                    None => format!("{}(closed)", $name),
                }
            }
        }
    };
}

/// Spawns an emulator for `model`, mapping errors.
fn spawn<M: DeviceModel>(py: Python<'_>, model: M) -> PyResult<Mutex<Option<Emulator<M>>>> {
    guard(|| {
        let e = py
            .detach(move || Emulator::spawn(model))
            .map_err(|e| crate::errors::hal_err(py, e))?;
        Ok(Mutex::new(Some(e)))
    })
}

/// The state dict of a RoboClaw model.
fn roboclaw_state<'py>(py: Python<'py>, m: &mut RoboClawModel) -> PyResult<Bound<'py, PyDict>> {
    let s = &m.state;
    let d = PyDict::new(py);
    d.set_item("address", s.address)?;
    d.set_item("duty", s.duty_fraction().to_vec())?;
    d.set_item("speed", s.speed.to_vec())?;
    d.set_item("encoder", s.encoder.to_vec())?;
    let modes: Vec<&str> = s
        .mode
        .iter()
        .map(|m| match m {
            DriveMode::Duty(_) => "duty",
            DriveMode::Speed { .. } => "speed",
        })
        .collect();
    d.set_item("mode", modes)?;
    d.set_item("stopped", s.is_stopped())?;
    d.set_item("battery_volts", f64::from(s.battery_decivolts) / 10.0)?;
    d.set_item("firmware", s.firmware.clone())?;
    d.set_item(
        "serial_timeout_s",
        s.serial_timeout.map(|t| t.as_secs_f64()),
    )?;
    d.set_item("timeouts_tripped", s.timeouts_tripped)?;
    let cmds: Vec<&str> = s.commands.iter().map(|c| c.name()).collect();
    d.set_item("commands", cmds)?;
    d.set_item("commands_dropped", s.commands.dropped())?;
    d.set_item("bad_crc_packets", s.bad_crc_packets)?;
    d.set_item("unknown_packets", s.unknown_packets)?;
    d.set_item("disconnected", s.disconnected)?;
    d.set_item("time_s", s.now.as_secs_f64())?;
    Ok(d)
}

/// An emulated RoboClaw. `state()`: `address`, `duty` (fractions of full, M1/left and
/// M2/right), `speed` and `encoder` (counts/s, counts), `mode` (`"duty"` / `"speed"` each),
/// `stopped`, `battery_volts`, `firmware`, `serial_timeout_s`, `timeouts_tripped`, `commands`
/// (names, in order: the latest 1,024), `commands_dropped` (older commands no longer listed),
/// `bad_crc_packets`, `unknown_packets`, `disconnected`, `time_s`.
///
/// Made stopped, answering at packet serial `address` on a new pseudo-terminal (`port`).
#[pyclass(
    frozen,
    module = "wheelleg._native.emulator",
    name = "RoboClawEmulator"
)]
pub struct PyRoboClawEmulator {
    inner: Mutex<Option<Emulator<RoboClawModel>>>,
}

emulator_methods!(
    PyRoboClawEmulator,
    RoboClawModel,
    "RoboClawEmulator",
    roboclaw_state,
    {
        /// A stopped RoboClaw (its parameters are described in the class's doc comment: pyo3
        /// drops this one).
        #[new]
        #[pyo3(signature = (address = 0x80))]
        fn py_new(py: Python<'_>, address: u8) -> PyResult<Self> {
            Ok(PyRoboClawEmulator {
                inner: spawn(py, RoboClawModel::new(address))?,
            })
        }

        /// Sets the emulated main battery voltage to `volts` (0-6553.5).
        fn set_battery_volts(&self, py: Python<'_>, volts: f64) -> PyResult<()> {
            if !(0.0..=6553.5).contains(&volts) {
                return Err(config_err(
                    py,
                    format!("volts must be in 0..=6553.5, got {volts}"),
                ));
            }
            with_emulator(py, &self.inner, |e| {
                e.with_model(|m| m.state.battery_decivolts = (volts * 10.0).round() as u16);
                Ok(())
            })
        }
    }
);

/// The state dict of a Sabertooth model.
fn sabertooth_state<'py>(py: Python<'py>, m: &mut SabertoothModel) -> PyResult<Bound<'py, PyDict>> {
    let s = &m.state;
    let d = PyDict::new(py);
    d.set_item("address", s.address)?;
    d.set_item("autobauded", s.autobauded)?;
    d.set_item("duty", s.duty_fraction().to_vec())?;
    d.set_item("motor", s.motor.to_vec())?;
    d.set_item("stopped", s.is_stopped())?;
    d.set_item(
        "serial_timeout_s",
        s.serial_timeout.map(|t| t.as_secs_f64()),
    )?;
    d.set_item("timeouts_tripped", s.timeouts_tripped)?;
    let cmds: Vec<&str> = s.commands.iter().map(|c| c.name()).collect();
    d.set_item("commands", cmds)?;
    d.set_item("commands_dropped", s.commands.dropped())?;
    d.set_item("ignored_packets", s.ignored_packets)?;
    d.set_item("disconnected", s.disconnected)?;
    d.set_item("time_s", s.now.as_secs_f64())?;
    Ok(d)
}

/// An emulated Sabertooth. `state()`: `address`, `autobauded`, `duty` (fractions of full,
/// motor 1/left and 2/right), `motor` (raw -127..127), `stopped`, `serial_timeout_s`,
/// `timeouts_tripped`, `commands` (names, in order: the latest 1,024), `commands_dropped`
/// (older commands no longer listed), `ignored_packets`, `disconnected`, `time_s`.
///
/// Made stopped, answering at packetized serial `address` on a new pseudo-terminal (`port`).
#[pyclass(
    frozen,
    module = "wheelleg._native.emulator",
    name = "SabertoothEmulator"
)]
pub struct PySabertoothEmulator {
    inner: Mutex<Option<Emulator<SabertoothModel>>>,
}

emulator_methods!(
    PySabertoothEmulator,
    SabertoothModel,
    "SabertoothEmulator",
    sabertooth_state,
    {
        /// A stopped Sabertooth (its parameters are described in the class's doc comment: pyo3
        /// drops this one).
        #[new]
        #[pyo3(signature = (address = 128))]
        fn py_new(py: Python<'_>, address: u8) -> PyResult<Self> {
            Ok(PySabertoothEmulator {
                inner: spawn(py, SabertoothModel::new(address))?,
            })
        }
    }
);

/// The state dict of an SSC-32 model.
fn ssc32_state<'py>(py: Python<'py>, m: &mut Ssc32Model) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("pulses", m.pulses().to_vec())?;
    d.set_item("moving", m.is_moving())?;
    d.set_item("connected", m.is_connected())?;
    d.set_item("ignored_lines", m.ignored_lines())?;
    let cmds: Vec<&str> = m.history().iter().map(|c| c.name()).collect();
    d.set_item("commands", cmds)?;
    d.set_item("commands_dropped", m.history().dropped())?;
    d.set_item("time_s", m.now().as_secs_f64())?;
    Ok(d)
}

/// An emulated SSC-32. `state()`: `pulses` (32 pulses now, us, 0 = off), `moving`,
/// `connected`, `ignored_lines`, `commands` (names of the commands received, in order: the
/// latest 256), `commands_dropped` (older commands no longer listed), `time_s`.
///
/// Made with every output off, answering on a new pseudo-terminal (`port`).
#[pyclass(frozen, module = "wheelleg._native.emulator", name = "Ssc32Emulator")]
pub struct PySsc32Emulator {
    inner: Mutex<Option<Emulator<Ssc32Model>>>,
}

emulator_methods!(PySsc32Emulator, Ssc32Model, "Ssc32Emulator", ssc32_state, {
    /// An SSC-32 with every output off, answering on a new pseudo-terminal.
    #[new]
    fn py_new(py: Python<'_>) -> PyResult<Self> {
        Ok(PySsc32Emulator {
            inner: spawn(py, Ssc32Model::new())?,
        })
    }
});

/// The state dict of a Maestro model.
fn maestro_state<'py>(py: Python<'py>, m: &mut MaestroModel) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("pulses", m.pulses_us())?;
    d.set_item("moving", m.is_moving())?;
    d.set_item("errors", m.errors())?;
    d.set_item("connected", m.is_connected())?;
    let cmds: Vec<&str> = m.history().iter().map(|c| c.name()).collect();
    d.set_item("commands", cmds)?;
    d.set_item("commands_dropped", m.history().dropped())?;
    Ok(d)
}

/// An emulated Pololu Maestro. `state()`: `pulses` (per channel now, us, 0 = off), `moving`,
/// `errors`, `connected`, `commands` (names, in order: the latest 256), `commands_dropped` (older
/// commands no longer listed).
///
/// Made with `channels` channels (6, 12, 18 or 24), Pololu device number `device`, `crc` on or
/// off, every output off, answering on a new pseudo-terminal (`port`).
#[pyclass(frozen, module = "wheelleg._native.emulator", name = "MaestroEmulator")]
pub struct PyMaestroEmulator {
    inner: Mutex<Option<Emulator<MaestroModel>>>,
}

emulator_methods!(
    PyMaestroEmulator,
    MaestroModel,
    "MaestroEmulator",
    maestro_state,
    {
        /// A Maestro (its parameters are described in the class's doc comment: pyo3 drops this
        /// one).
        #[new]
        #[pyo3(signature = (channels = 24, device = 12, crc = false))]
        fn py_new(py: Python<'_>, channels: u8, device: u8, crc: bool) -> PyResult<Self> {
            if ![6, 12, 18, 24].contains(&channels) {
                return Err(config_err(
                    py,
                    format!("channels must be 6, 12, 18 or 24, got {channels}"),
                ));
            }
            let config = MaestroModelConfig {
                channels,
                device,
                crc,
                ..MaestroModelConfig::default()
            };
            Ok(PyMaestroEmulator {
                inner: spawn(py, MaestroModel::new(config))?,
            })
        }
    }
);

/// Adds the `emulator` submodule to `m` (and to `sys.modules`, so that
/// `import wheelleg._native.emulator` works).
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let sub = PyModule::new(py, "emulator")?;
    sub.setattr(
        "__doc__",
        "Device emulators answering on pseudo-terminals, for tests and the digital twin.",
    )?;
    sub.add_class::<PyRoboClawEmulator>()?;
    sub.add_class::<PySabertoothEmulator>()?;
    sub.add_class::<PySsc32Emulator>()?;
    sub.add_class::<PyMaestroEmulator>()?;
    m.add_submodule(&sub)?;
    py.import("sys")?
        .getattr("modules")?
        .set_item("wheelleg._native.emulator", &sub)?;
    Ok(())
}
