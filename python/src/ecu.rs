//! From an actor trained anywhere to the ECU: [`export_onnx_actor`] runs
//! `headway export` (ONNX → `.hwp` blob, quantisation report, closed-loop
//! divergence) on an outside ONNX actor, and [`Firmware`] runs the firmware
//! controller on that blob in process, over the wire format of
//! `headway.dbc`, so Python can set fixed point beside float.

use std::path::{Path, PathBuf};

use headway_report::commands::export::export_to;
use headway_sim::models::firmware::{FirmwareConfig, FirmwareModel};
use headway_sim::models::{BatchInputs, CarFollowingModel};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::value_error;

/// Export the ONNX actor at `onnx` into `out_dir` (`policy.hwp`,
/// `quant_report.json`/`.md`, `closed_loop.csv`) as `headway export --onnx
/// ONNX --out OUT_DIR [--events EVENTS]` does (default events: the test
/// events of the data folder). Returns the quantisation report as JSON.
#[pyfunction]
#[pyo3(signature = (onnx, out_dir, events=None, data=None))]
pub fn export_onnx_actor(
    onnx: PathBuf,
    out_dir: PathBuf,
    events: Option<PathBuf>,
    data: Option<PathBuf>,
) -> PyResult<String> {
    let events = match events {
        Some(e) => e,
        None => {
            let data = headway_io::data_dir::resolve(data.as_deref()).map_err(value_error)?;
            headway_io::data_dir::test_events(&data)
        }
    };
    let report = export_to(&onnx, &events, &out_dir).map_err(value_error)?;
    serde_json::to_string(&report).map_err(|e| value_error(e.into()))
}

self_cell::self_cell!(
    /// The blob and the controller that reads it.
    struct Loaded {
        owner: Vec<u8>,
        #[covariant]
        dependent: FirmwareModel,
    }
);

/// The firmware controller on a `.hwp` blob, one 100 ms cycle per
/// [`Firmware::step`]: the same controller, E2E checks, mode machine and
/// safety envelope as the ECU (`headway_sim::models::firmware`).
#[pyclass(module = "headway._headway", unsendable)]
pub struct Firmware {
    loaded: Loaded,
}

impl Firmware {
    fn load(blob: Vec<u8>) -> anyhow::Result<Loaded> {
        Loaded::try_new(blob, |b| FirmwareModel::new(b, FirmwareConfig::default()))
    }
}

#[pymethods]
impl Firmware {
    /// A controller on `blob`: the path of a `.hwp` file, or its bytes.
    #[new]
    fn new(blob: &Bound<'_, PyAny>) -> PyResult<Self> {
        let bytes: Vec<u8> = if let Ok(b) = blob.extract::<Vec<u8>>() {
            b
        } else {
            let path: PathBuf = blob.extract().map_err(|_| {
                PyValueError::new_err("blob must be the path of a .hwp file or its bytes")
            })?;
            std::fs::read(&path).map_err(|e| {
                PyValueError::new_err(format!("cannot read {}: {e}", Path::new(&path).display()))
            })?
        };
        let loaded = Self::load(bytes).map_err(value_error)?;
        Ok(Self { loaded })
    }

    /// One control cycle: the radar's gap (m; `None` or `inf`: no target)
    /// and relative speed, the ego speed and the selected time gap in;
    /// the commanded acceleration (m/s²) out.
    #[pyo3(signature = (gap_m, rel_speed_mps, speed_mps, time_gap_s))]
    fn step(
        &mut self,
        gap_m: Option<f64>,
        rel_speed_mps: f64,
        speed_mps: f64,
        time_gap_s: f64,
    ) -> f64 {
        let gap = [gap_m.unwrap_or(f64::INFINITY)];
        let (dv, v, t) = ([rel_speed_mps], [speed_mps], [time_gap_s]);
        let input = BatchInputs {
            speed_mps: &v,
            rel_speed_mps: &dv,
            gap_m: &gap,
            time_gap_s: &t,
        };
        let mut out = [0.0];
        self.loaded
            .with_dependent_mut(|_, m| m.accelerations(&input, &mut out));
        out[0]
    }

    /// A fresh controller on the same blob (power-on state).
    fn reset(&mut self) -> PyResult<()> {
        let blob = self.loaded.borrow_owner().clone();
        self.loaded = Self::load(blob).map_err(value_error)?;
        Ok(())
    }

    /// The `PolicyId` the controller reports (CRC-32 of the blob).
    #[getter]
    fn policy_id(&self) -> u32 {
        self.loaded.borrow_dependent().policy_id()
    }

    /// Cycles run, cycles not `Active`, cycles the envelope changed the
    /// command, receive errors.
    #[getter]
    fn stats(&self) -> (u64, u64, u64, u64) {
        let s = self.loaded.borrow_dependent().stats();
        (s.cycles, s.not_active, s.interventions, s.rx_errors)
    }
}
