//! `headway._headway`: the Rust side of the Python package `headway`.
//!
//! Everything here is a thin binding over the workspace crates, so Python
//! runs the same code as the `headway` command line:
//!
//! - [`env`]: `headway train`'s environment, one at a time (`Env`) or a
//!   vector stepped in one call (`VecEnv`); the gymnasium classes wrap them
//!   in `headway/envs.py`;
//! - [`science`]: IDM, VT-CPFM-1, the reward terms, the OU leader, the
//!   platoon simulation and Edie's fundamental diagram on numpy arrays;
//! - [`ecu`]: an outside ONNX actor through `headway export` to a `.hwp`
//!   blob, and the firmware controller in process (`Firmware`).
//!
//! Errors come back as `ValueError` with the whole cause chain (file,
//! line, flag), as the command line prints them.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

mod ecu;
mod env;
mod science;

/// An `anyhow` error as a Python `ValueError` with its cause chain.
fn value_error(e: anyhow::Error) -> PyErr {
    PyValueError::new_err(format!("{e:#}"))
}

#[pymodule]
fn _headway(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<env::Env>()?;
    m.add_class::<env::VecEnv>()?;
    m.add_class::<ecu::Firmware>()?;
    m.add_function(wrap_pyfunction!(science::idm_accel, m)?)?;
    m.add_function(wrap_pyfunction!(science::fuel_rate, m)?)?;
    m.add_function(wrap_pyfunction!(science::reward_terms, m)?)?;
    m.add_function(wrap_pyfunction!(science::ou_leader, m)?)?;
    m.add_function(wrap_pyfunction!(science::simulate_platoon, m)?)?;
    m.add_function(wrap_pyfunction!(science::edie_fd, m)?)?;
    m.add_function(wrap_pyfunction!(ecu::export_onnx_actor, m)?)?;
    Ok(())
}
