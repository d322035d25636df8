//! Python bindings of wheelleg: the `wheelleg._native` extension module.
//!
//! All conversion code lives in this crate: numpy frames in without a copy ([`frame`]), the
//! vision kernels and the pipeline of terrain-core ([`vision`]), the servo and motor controllers
//! of rover-hal ([`devices`]) and the gaits, configuration and reconfiguration controller
//! ([`control`]). Every entry point runs in [`errors::guard`] (a Rust panic becomes a
//! `WheellegError`) and releases the GIL around its kernel (`py.detach`).
#![deny(missing_docs)]

pub mod control;
pub mod devices;
pub mod emulators;
pub mod errors;
pub mod frame;
pub mod pipeline;
pub mod regions;
pub mod sim;
pub mod vision;

use pyo3::prelude::*;

/// The `wheelleg._native` module: vision kernels, the pipeline and the detector
/// (terrain-core), servo and motor controllers and the reconfiguration controller (rover-hal).
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // Load numpy's C API now, at import: loaded lazily by the first array call instead, a Ctrl-C
    // arriving during that import panicked inside the numpy crate (seen in the driver's first
    // frame). An import error here is an ordinary Python exception.
    let py = m.py();
    py.import("numpy")?;
    let _ = py.None().into_bound(py).cast::<numpy::PyUntypedArray>();
    errors::register(m)?;
    vision::register(m)?;
    pipeline::register(m)?;
    devices::register(m)?;
    control::register(m)?;
    sim::register(m)?;
    Ok(())
}

#[cfg(test)]
pub(crate) mod testing {
    //! Helpers for the unit tests: an embedded interpreter with the exception classes
    //! registered.
    use pyo3::prelude::*;

    /// Runs `f` attached to an initialised interpreter in which the exception hierarchy exists.
    pub fn with_py<R>(f: impl FnOnce(Python<'_>) -> R) -> R {
        Python::initialize();
        Python::attach(|py| {
            let m = PyModule::new(py, "_native_test").expect("a scratch module");
            crate::errors::register(&m).expect("the exception classes register");
            f(py)
        })
    }

    /// The name of the exception class of `e`.
    pub fn class_name(py: Python<'_>, e: &PyErr) -> String {
        e.get_type(py)
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default()
    }

    /// `str(e)`.
    pub fn message(py: Python<'_>, e: &PyErr) -> String {
        e.value(py).to_string()
    }
}
