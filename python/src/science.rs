//! The science functions on numpy arrays, each the workspace function the
//! command line runs (`docs/science.md`): IDM (§5), VT-CPFM-1 (§7), the
//! reward terms (§2), the OU leader (§4), the platoon simulation (§1, §5)
//! and Edie's fundamental diagram on parallelograms (§6). The Python side
//! (`headway/science.py`) broadcasts arguments and names the results.

use std::path::PathBuf;

use headway_report::commands::models::IdmSet;
use headway_report::commands::policy_file;
use headway_rl::td3::Td3Config;
use headway_sim::fd::{estimate, FdConfig};
use headway_sim::fuel::vtcpfm::{fuel_rate as vtcpfm_fuel_rate, VtCpfmParams};
use headway_sim::leaders::ou::{self, OuConfig};
use headway_sim::leaders::Leader;
use headway_sim::models::idm::idm_accel as idm;
use headway_sim::models::CarFollowingModel;
use headway_sim::platoon::{simulate, PlatoonConfig, Slot};
use headway_sim::reward::{reward, RewardInputs};
use headway_sim::trajectory::{Trajectories, VehiclePath};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::value_error;

/// The IDM parameter set of a name, as `--idm-set` takes it.
fn idm_set(name: &str) -> PyResult<IdmSet> {
    match name {
        "spec" => Ok(IdmSet::Spec),
        "treiber2000" => Ok(IdmSet::Treiber2000),
        other => Err(PyValueError::new_err(format!(
            "idm_set must be 'spec' or 'treiber2000', got '{other}'"
        ))),
    }
}

/// Equal-length 1-D arrays as slices (the Python side broadcasts first).
fn columns<'a, const N: usize>(
    names: [&str; N],
    arrays: [&'a PyReadonlyArray1<'_, f64>; N],
) -> PyResult<[&'a [f64]; N]> {
    let mut out = [&[][..]; N];
    for (i, a) in arrays.iter().enumerate() {
        out[i] = a.as_slice()?;
        if out[i].len() != out[0].len() {
            return Err(PyValueError::new_err(format!(
                "{} has {} entries, {} has {}",
                names[i],
                out[i].len(),
                names[0],
                out[0].len()
            )));
        }
    }
    Ok(out)
}

/// IDM's acceleration (`docs/science.md` §5) per row, m/s².
#[pyfunction]
#[pyo3(signature = (speed, rel_speed, gap, time_gap, idm_set="spec"))]
pub fn idm_accel<'py>(
    py: Python<'py>,
    speed: PyReadonlyArray1<'py, f64>,
    rel_speed: PyReadonlyArray1<'py, f64>,
    gap: PyReadonlyArray1<'py, f64>,
    time_gap: PyReadonlyArray1<'py, f64>,
    idm_set: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let p = self::idm_set(idm_set)?.params();
    let [v, dv, s, t] = columns(
        ["speed", "rel_speed", "gap", "time_gap"],
        [&speed, &rel_speed, &gap, &time_gap],
    )?;
    let out: Vec<f64> = (0..v.len())
        .map(|i| idm(&p, v[i], dv[i], s[i], t[i]))
        .collect();
    Ok(out.into_pyarray(py))
}

/// VT-CPFM-1's fuel rate (`docs/science.md` §7) per row, L/s, with the
/// corrected SI parameters (`headway fuel --units si`).
#[pyfunction]
pub fn fuel_rate<'py>(
    py: Python<'py>,
    speed: PyReadonlyArray1<'py, f64>,
    accel: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let p = VtCpfmParams::default();
    let [v, a] = columns(["speed", "accel"], [&speed, &accel])?;
    let out: Vec<f64> = (0..v.len())
        .map(|i| vtcpfm_fuel_rate(&p, v[i], a[i]))
        .collect();
    Ok(out.into_pyarray(py))
}

/// Every reward term (`docs/science.md` §2) per row, as a dict of arrays,
/// with the reward of `config` (a TD3 TOML; none: the defaults).
#[pyfunction]
#[pyo3(signature = (gap, speed, leader_speed, time_gap, accel, prev_accel, config=None))]
#[allow(clippy::too_many_arguments)]
pub fn reward_terms<'py>(
    py: Python<'py>,
    gap: PyReadonlyArray1<'py, f64>,
    speed: PyReadonlyArray1<'py, f64>,
    leader_speed: PyReadonlyArray1<'py, f64>,
    time_gap: PyReadonlyArray1<'py, f64>,
    accel: PyReadonlyArray1<'py, f64>,
    prev_accel: PyReadonlyArray1<'py, f64>,
    config: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = match config {
        Some(p) => Td3Config::load(&p).map_err(value_error)?,
        None => Td3Config::default(),
    };
    let r = &cfg.env.reward;
    let [s, v, vl, t, a, ap] = columns(
        [
            "gap",
            "speed",
            "leader_speed",
            "time_gap",
            "accel",
            "prev_accel",
        ],
        [&gap, &speed, &leader_speed, &time_gap, &accel, &prev_accel],
    )?;
    let n = s.len();
    let names = [
        "ttc_s", "f_ttc", "f_eff", "f_jerk", "f_speed", "f_fuel", "f_cth", "f_gap", "total",
    ];
    let mut cols: Vec<Vec<f64>> = vec![Vec::with_capacity(n); names.len()];
    let mut collision = Vec::with_capacity(n);
    for i in 0..n {
        let x = reward(
            r,
            &RewardInputs {
                gap_m: s[i],
                speed_mps: v[i],
                leader_speed_mps: vl[i],
                time_gap_s: t[i],
                accel_mps2: a[i],
                prev_accel_mps2: ap[i],
            },
        );
        let row = [
            x.ttc_s, x.f_ttc, x.f_eff, x.f_jerk, x.f_speed, x.f_fuel, x.f_cth, x.f_gap, x.total,
        ];
        for (c, val) in cols.iter_mut().zip(row) {
            c.push(val);
        }
        collision.push(x.collision);
    }
    let d = PyDict::new(py);
    for (name, c) in names.iter().zip(cols) {
        d.set_item(*name, c.into_pyarray(py))?;
    }
    d.set_item("collision", collision.into_pyarray(py))?;
    Ok(d)
}

/// The seeded OU leader of `docs/science.md` §4 (`headway simulate --leader
/// ou`, `headway fd`): `(speed, accel)`, one sample per 0.1 s.
#[pyfunction]
#[pyo3(signature = (seed, duration_s=900.0))]
#[allow(clippy::type_complexity)]
pub fn ou_leader<'py>(
    py: Python<'py>,
    seed: u64,
    duration_s: f64,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
    let cfg = OuConfig {
        total_s: duration_s,
        ..OuConfig::default()
    };
    let ou = ou::generate(&cfg, seed).map_err(value_error)?;
    Ok((
        ou.leader.speed_mps.into_pyarray(py),
        ou.leader.accel_mps2.into_pyarray(py),
    ))
}

/// A `(vehicles, steps)` array of one field of every vehicle.
fn field<'py>(
    py: Python<'py>,
    tr: &Trajectories,
    f: impl Fn(&VehiclePath) -> &Vec<f64>,
) -> Bound<'py, PyArray2<f64>> {
    let (rows, cols) = (tr.vehicles.len(), tr.steps());
    let flat: Vec<f64> = tr
        .vehicles
        .iter()
        .flat_map(|p| f(p).iter().copied())
        .collect();
    Array2::from_shape_vec((rows, cols), flat)
        .expect("every vehicle has `steps` samples")
        .into_pyarray(py)
}

/// The platoon of `docs/science.md` §1 and §5 behind a leader
/// (`headway simulate`): follower `i` is driven by `models[slot_model[i]]`
/// (each a `--policy` spec: `idm`, `cth`, an actor.json, an .onnx or a
/// .hwp) at time gap `time_gaps[i]`; the initial gaps are drawn with
/// `seed`. Returns `x_m`, `v_mps`, `a_mps2` as `(1 + followers, steps)`
/// arrays (row 0 the leader), `length_m` and the collisions (JSON).
#[pyfunction]
#[pyo3(signature = (leader_speed, leader_accel, models, slot_model, time_gaps, seed, dt=0.1, idm_set="spec"))]
#[allow(clippy::too_many_arguments)]
pub fn simulate_platoon<'py>(
    py: Python<'py>,
    leader_speed: Vec<f64>,
    leader_accel: Vec<f64>,
    models: Vec<String>,
    slot_model: Vec<usize>,
    time_gaps: Vec<f64>,
    seed: u64,
    dt: f64,
    idm_set: &str,
) -> PyResult<Bound<'py, PyDict>> {
    if leader_speed.len() != leader_accel.len() {
        return Err(PyValueError::new_err(format!(
            "leader_speed has {} samples, leader_accel {}",
            leader_speed.len(),
            leader_accel.len()
        )));
    }
    if slot_model.len() != time_gaps.len() {
        return Err(PyValueError::new_err(format!(
            "{} followers' models but {} time gaps",
            slot_model.len(),
            time_gaps.len()
        )));
    }
    let set = self::idm_set(idm_set)?;
    let files = models
        .iter()
        .map(|m| policy_file::load(m, set).map_err(value_error))
        .collect::<PyResult<Vec<_>>>()?;
    let mut boxed = files
        .iter()
        .map(|f| f.model().map_err(value_error))
        .collect::<PyResult<Vec<_>>>()?;
    let mut refs: Vec<&mut dyn CarFollowingModel> =
        boxed.iter_mut().map(|b| b.as_mut() as _).collect();
    // `headway simulate`'s platoon (lengths, initial gaps from `seed`),
    // with one slot per follower.
    let cfg = PlatoonConfig {
        slots: slot_model
            .iter()
            .zip(&time_gaps)
            .map(|(&model, &time_gap_s)| Slot { model, time_gap_s })
            .collect(),
        ..PlatoonConfig::uniform(0, 0.0, seed)
    };
    let leader = Leader {
        dt,
        speed_mps: leader_speed,
        accel_mps2: leader_accel,
    };
    let run = simulate(&cfg, &leader, &mut refs).map_err(value_error)?;
    let tr = &run.trajectories;
    let d = PyDict::new(py);
    d.set_item("x_m", field(py, tr, |p| &p.x_m))?;
    d.set_item("v_mps", field(py, tr, |p| &p.v_mps))?;
    d.set_item("a_mps2", field(py, tr, |p| &p.a_mps2))?;
    let lengths: Vec<f64> = tr.vehicles.iter().map(|p| p.length_m).collect();
    d.set_item("length_m", lengths.into_pyarray(py))?;
    d.set_item("dt", tr.dt)?;
    d.set_item(
        "collisions_json",
        serde_json::to_string(&run.collisions).map_err(|e| value_error(e.into()))?,
    )?;
    Ok(d)
}

/// Edie's fundamental diagram on parallelograms (`docs/science.md` §6,
/// `headway fd`) of trajectories given as `(vehicles, steps)` arrays (row 0
/// the leader), with `config` a JSON object of `FdConfig` fields (none:
/// the defaults) and `seed` the candidates' shuffle. Returns the
/// `FdResult` as JSON.
#[pyfunction]
#[pyo3(signature = (x_m, v_mps, a_mps2, length_m, dt, seed, config=None, t0=0.0))]
#[allow(clippy::too_many_arguments)]
pub fn edie_fd(
    x_m: PyReadonlyArray2<'_, f64>,
    v_mps: PyReadonlyArray2<'_, f64>,
    a_mps2: PyReadonlyArray2<'_, f64>,
    length_m: PyReadonlyArray1<'_, f64>,
    dt: f64,
    seed: u64,
    config: Option<String>,
    t0: f64,
) -> PyResult<String> {
    let cfg: FdConfig = match config {
        None => FdConfig::default(),
        Some(text) => serde_json::from_str(&text)
            .map_err(|e| PyValueError::new_err(format!("edie_fd config: {e}")))?,
    };
    let (x, v, a) = (x_m.as_array(), v_mps.as_array(), a_mps2.as_array());
    let lengths = length_m.as_slice()?;
    if x.shape() != v.shape() || x.shape() != a.shape() || lengths.len() != x.shape()[0] {
        return Err(PyValueError::new_err(format!(
            "x_m {:?}, v_mps {:?}, a_mps2 {:?} and length_m ({}) must describe the same vehicles and steps",
            x.shape(),
            v.shape(),
            a.shape(),
            lengths.len()
        )));
    }
    let vehicles = (0..x.shape()[0])
        .map(|i| VehiclePath {
            length_m: lengths[i],
            x_m: x.row(i).to_vec(),
            v_mps: v.row(i).to_vec(),
            a_mps2: a.row(i).to_vec(),
        })
        .collect();
    let tr = Trajectories { dt, t0, vehicles };
    let fd = estimate(&tr, &cfg, seed).map_err(|e| PyValueError::new_err(e.to_string()))?;
    serde_json::to_string(&fd).map_err(|e| value_error(e.into()))
}
