//! The Python exception hierarchy of `wheelleg._native`, the mapping of the Rust crates' errors
//! onto it, and the panic guard every entry point runs in.
//!
//! ```text
//! WheellegError(Exception)
//! ├── FrameError(WheellegError, ValueError)       bad frames (dtype, shape, strides, sizes)
//! ├── ConfigError(WheellegError, ValueError)      bad parameters, limits, gaits, configurations
//! └── DeviceError(WheellegError, OSError)         a servo or motor controller failed
//!     ├── DeviceTimeout(DeviceError, TimeoutError)
//!     ├── DeviceDisconnected(DeviceError, ConnectionError)
//!     └── ChecksumError(DeviceError)
//! ```
//!
//! `WheellegError` is a static type (`create_exception!`); the others need two bases, which
//! `create_exception!` cannot express, so [`register`] builds them once at import with
//! `type(name, bases, namespace)` and keeps them in [`PyOnceLock`]s.

use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};
use std::panic::{AssertUnwindSafe, catch_unwind};

pyo3::create_exception!(
    wheelleg._native,
    WheellegError,
    PyException,
    "Base class of every error raised by wheelleg."
);

/// The kinds of error `_native` raises, one per Python exception class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `WheellegError`: internal errors (a Rust panic) and anything unclassified.
    Wheelleg,
    /// `FrameError`: an unusable frame.
    Frame,
    /// `ConfigError`: a parameter or configuration out of range.
    Config,
    /// `DeviceError`: any other device failure.
    Device,
    /// `DeviceTimeout`: no (complete) reply in time.
    Timeout,
    /// `DeviceDisconnected`: the port is gone.
    Disconnected,
    /// `ChecksumError`: a reply with a bad checksum.
    Checksum,
}

static FRAME_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static CONFIG_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static DEVICE_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static DEVICE_TIMEOUT: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static DEVICE_DISCONNECTED: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static CHECKSUM_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// `type(name, bases, {"__module__": "wheelleg._native", "__doc__": doc})`.
fn make_type<'py>(
    py: Python<'py>,
    name: &str,
    bases: &[Bound<'py, PyAny>],
    doc: &str,
) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__module__", "wheelleg._native")?;
    ns.set_item("__doc__", doc)?;
    let bases = PyTuple::new(py, bases)?;
    let builtins = py.import("builtins")?;
    let ty = builtins.getattr("type")?.call1((name, bases, ns))?;
    Ok(ty.cast_into::<PyType>()?.unbind())
}

/// Creates the exception classes (once) and adds them to the module `m`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let base = py.get_type::<WheellegError>().into_any();
    let value_error = py.get_type::<pyo3::exceptions::PyValueError>().into_any();
    let os_error = py.get_type::<pyo3::exceptions::PyOSError>().into_any();
    let timeout_error = py.get_type::<pyo3::exceptions::PyTimeoutError>().into_any();
    let connection_error = py
        .get_type::<pyo3::exceptions::PyConnectionError>()
        .into_any();
    m.add("WheellegError", base.clone())?;

    let frame = FRAME_ERROR.get_or_try_init(py, || {
        make_type(
            py,
            "FrameError",
            &[base.clone(), value_error.clone()],
            "A frame is unusable: wrong dtype or number of dimensions, empty, negative or\n\
             column strides, or a size that does not match.",
        )
    })?;
    m.add("FrameError", frame.bind(py))?;
    let config = CONFIG_ERROR.get_or_try_init(py, || {
        make_type(
            py,
            "ConfigError",
            &[base.clone(), value_error.clone()],
            "A parameter, limit, gait or rover configuration is invalid.",
        )
    })?;
    m.add("ConfigError", config.bind(py))?;
    let device = DEVICE_ERROR.get_or_try_init(py, || {
        make_type(
            py,
            "DeviceError",
            &[base.clone(), os_error.clone()],
            "A servo or motor controller failed (I/O error, no acknowledgement, unsupported \
             command).",
        )
    })?;
    let device_any = device.bind(py).clone().into_any();
    m.add("DeviceError", device.bind(py))?;
    let timeout = DEVICE_TIMEOUT.get_or_try_init(py, || {
        make_type(
            py,
            "DeviceTimeout",
            &[device_any.clone(), timeout_error.clone()],
            "A device did not answer (completely) before its deadline, after every attempt.",
        )
    })?;
    m.add("DeviceTimeout", timeout.bind(py))?;
    let disconnected = DEVICE_DISCONNECTED.get_or_try_init(py, || {
        make_type(
            py,
            "DeviceDisconnected",
            &[device_any.clone(), connection_error.clone()],
            "The device's port is gone (unplugged, broken pipe, end of stream): reopen it.",
        )
    })?;
    m.add("DeviceDisconnected", disconnected.bind(py))?;
    let checksum = CHECKSUM_ERROR.get_or_try_init(py, || {
        make_type(
            py,
            "ChecksumError",
            std::slice::from_ref(&device_any),
            "A device's reply had a wrong checksum or CRC.",
        )
    })?;
    m.add("ChecksumError", checksum.bind(py))?;
    Ok(())
}

/// A Python exception of `kind` with the message `msg`.
pub fn new_err(py: Python<'_>, kind: Kind, msg: impl Into<String>) -> PyErr {
    let msg: String = msg.into();
    let cell = match kind {
        Kind::Wheelleg => return WheellegError::new_err(msg),
        Kind::Frame => &FRAME_ERROR,
        Kind::Config => &CONFIG_ERROR,
        Kind::Device => &DEVICE_ERROR,
        Kind::Timeout => &DEVICE_TIMEOUT,
        Kind::Disconnected => &DEVICE_DISCONNECTED,
        Kind::Checksum => &CHECKSUM_ERROR,
    };
    match cell.get(py) {
        Some(ty) => PyErr::from_type(ty.bind(py).clone(), (msg,)),
        // Only reachable if the module was not initialised, which cannot happen for a caller
        // inside it; keep the message anyway.
        None => WheellegError::new_err(msg),
    }
}

/// A `FrameError` with `msg`.
pub fn frame_err(py: Python<'_>, msg: impl Into<String>) -> PyErr {
    new_err(py, Kind::Frame, msg)
}

/// A `ConfigError` with `msg`.
pub fn config_err(py: Python<'_>, msg: impl Into<String>) -> PyErr {
    new_err(py, Kind::Config, msg)
}

/// The exception kind of a terrain-core error: frames -> `FrameError`, everything else
/// (parameters, timestamps) -> `ConfigError`.
pub fn terrain_kind(e: &terrain_core::Error) -> Kind {
    match e {
        terrain_core::Error::Frame(_) => Kind::Frame,
        _ => Kind::Config,
    }
}

/// A terrain-core error as its Python exception, with its message.
pub fn terrain_err(py: Python<'_>, e: terrain_core::Error) -> PyErr {
    new_err(py, terrain_kind(&e), e.to_string())
}

/// A terrain-core frame error as a `FrameError`.
pub fn frame_error(py: Python<'_>, e: terrain_core::FrameError) -> PyErr {
    frame_err(py, e.to_string())
}

/// The exception kind of a rover-hal error.
pub fn hal_kind(e: &rover_hal::Error) -> Kind {
    use rover_hal::Error as E;
    match e {
        E::Timeout { .. } => Kind::Timeout,
        E::Disconnected { .. } => Kind::Disconnected,
        E::Checksum { .. } => Kind::Checksum,
        E::Config(_) | E::OutOfLimits { .. } | E::InvalidArgument { .. } => Kind::Config,
        _ => Kind::Device,
    }
}

/// A rover-hal error as its Python exception, with its message.
pub fn hal_err(py: Python<'_>, e: rover_hal::Error) -> PyErr {
    new_err(py, hal_kind(&e), e.to_string())
}

/// The text of a panic payload.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".to_owned()
    }
}

/// Runs `f`, turning a Rust panic into a `WheellegError` that carries the panic's message
/// (instead of pyo3's `PanicException`, a `BaseException` that `except Exception` misses).
pub fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => Err(WheellegError::new_err(format!(
            "internal error in wheelleg (a Rust panic, please report it): {}",
            panic_message(payload.as_ref())
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panic_message_reads_str_and_string() {
        assert_eq!(panic_message(&"boom"), "boom");
        assert_eq!(panic_message(&String::from("bang")), "bang");
        assert_eq!(panic_message(&42_u8), "unknown panic payload");
    }

    #[test]
    fn hal_errors_map_to_their_kinds() {
        use rover_hal::Error as E;
        let t = E::Timeout {
            device: "d".into(),
            port: "p".into(),
            command: "c".into(),
            deadline: std::time::Duration::from_millis(5),
            attempts: 2,
        };
        assert_eq!(hal_kind(&t), Kind::Timeout);
        let d = E::Disconnected {
            device: "d".into(),
            port: "p".into(),
            command: "c".into(),
            source: std::io::Error::from(std::io::ErrorKind::BrokenPipe),
        };
        assert_eq!(hal_kind(&d), Kind::Disconnected);
        let c = E::Checksum {
            device: "d".into(),
            port: "p".into(),
            command: "c".into(),
            expected: 1,
            got: 2,
        };
        assert_eq!(hal_kind(&c), Kind::Checksum);
        assert_eq!(hal_kind(&E::Config("x".into())), Kind::Config);
        let o = E::OutOfLimits {
            channel: 3,
            pulse_us: 2600,
            min_us: 500,
            max_us: 2500,
        };
        assert_eq!(hal_kind(&o), Kind::Config);
        let a = E::InvalidArgument {
            device: "d".into(),
            command: "c".into(),
            reason: "r".into(),
        };
        assert_eq!(hal_kind(&a), Kind::Config);
        let u = E::Unsupported {
            device: "d".into(),
            command: "c".into(),
        };
        assert_eq!(hal_kind(&u), Kind::Device);
        let n = E::NoAck {
            device: "d".into(),
            port: "p".into(),
            command: "c".into(),
            got: None,
        };
        assert_eq!(hal_kind(&n), Kind::Device);
    }

    #[test]
    fn hierarchy_has_the_documented_bases() {
        use crate::testing::with_py;
        use pyo3::exceptions::{
            PyConnectionError, PyException, PyOSError, PyTimeoutError, PyValueError,
        };
        with_py(|py| {
            let frame = new_err(py, Kind::Frame, "bad frame");
            assert!(frame.is_instance_of::<WheellegError>(py));
            assert!(frame.is_instance_of::<PyValueError>(py));
            assert!(!frame.is_instance_of::<PyOSError>(py));
            assert_eq!(frame.value(py).to_string(), "bad frame");
            let config = new_err(py, Kind::Config, "bad value");
            assert!(config.is_instance_of::<WheellegError>(py));
            assert!(config.is_instance_of::<PyValueError>(py));
            let device = new_err(py, Kind::Device, "x");
            assert!(device.is_instance_of::<PyOSError>(py));
            assert!(!device.is_instance_of::<PyValueError>(py));
            let timeout = new_err(py, Kind::Timeout, "late");
            assert!(timeout.is_instance_of::<PyTimeoutError>(py));
            assert!(timeout.is_instance_of::<WheellegError>(py));
            assert!(
                timeout
                    .value(py)
                    .is_instance(DEVICE_ERROR.get(py).unwrap().bind(py))
                    .unwrap()
            );
            let gone = new_err(py, Kind::Disconnected, "gone");
            assert!(gone.is_instance_of::<PyConnectionError>(py));
            let crc = new_err(py, Kind::Checksum, "crc");
            assert!(crc.is_instance_of::<PyOSError>(py));
            assert!(!crc.is_instance_of::<PyTimeoutError>(py));
            let base = new_err(py, Kind::Wheelleg, "internal");
            assert!(base.is_instance_of::<PyException>(py));
            assert!(!base.is_instance_of::<PyValueError>(py));
            for (kind, name) in [
                (Kind::Frame, "FrameError"),
                (Kind::Config, "ConfigError"),
                (Kind::Device, "DeviceError"),
                (Kind::Timeout, "DeviceTimeout"),
                (Kind::Disconnected, "DeviceDisconnected"),
                (Kind::Checksum, "ChecksumError"),
                (Kind::Wheelleg, "WheellegError"),
            ] {
                let e = new_err(py, kind, "m");
                assert_eq!(crate::testing::class_name(py, &e), name);
                let module: String = e
                    .get_type(py)
                    .getattr("__module__")
                    .unwrap()
                    .extract()
                    .unwrap();
                assert_eq!(module, "wheelleg._native");
            }
        });
    }

    #[test]
    fn guard_turns_a_panic_into_wheelleg_error() {
        use crate::testing::{class_name, message, with_py};
        with_py(|py| {
            let e = guard(|| -> PyResult<()> { panic!("boom at pixel 7") }).unwrap_err();
            assert_eq!(class_name(py, &e), "WheellegError");
            assert!(
                message(py, &e).contains("boom at pixel 7"),
                "{}",
                message(py, &e)
            );
            assert_eq!(guard(|| Ok(5)).unwrap(), 5);
            let e = guard(|| -> PyResult<()> { Err(config_err(py, "mu1 too big")) }).unwrap_err();
            assert_eq!(class_name(py, &e), "ConfigError");
        });
    }

    #[test]
    fn terrain_errors_raise_with_their_message() {
        use crate::testing::{class_name, message, with_py};
        with_py(|py| {
            let e = terrain_err(
                py,
                terrain_core::Error::param("mu1", 2.0, "must be in (0, 1]"),
            );
            assert_eq!(class_name(py, &e), "ConfigError");
            assert!(message(py, &e).contains("mu1"));
            let f = terrain_err(
                py,
                terrain_core::FrameError::StrideTooSmall {
                    stride: 3,
                    width: 4,
                }
                .into(),
            );
            assert_eq!(class_name(py, &f), "FrameError");
            assert!(message(py, &f).contains("stride 3"));
        });
    }

    #[test]
    fn terrain_errors_map_to_their_kinds() {
        let f = terrain_core::Error::Frame(terrain_core::FrameError::Empty {
            width: 0,
            height: 3,
        });
        assert_eq!(terrain_kind(&f), Kind::Frame);
        let p = terrain_core::Error::param("mu1", 2.0, "must be in (0, 1]");
        assert_eq!(terrain_kind(&p), Kind::Config);
    }
}
