//! `headway train`'s environment for Python: [`Env`] (one) and [`VecEnv`]
//! (n stepped in one call, auto-reset in the same step).
//!
//! Episodes start as the trainer starts them ([`CarFollowingEnv::reset_episode`]:
//! a random event, a random T of the config, the config's leader noise);
//! with a fixed `time_gap` the event is drawn and T is that value. The
//! observation is `(v, Δv, S, T)` normalised as the policy normalises it
//! (`(s − obs_offset) / obs_scale` of the config, float32), the action the
//! acceleration in m/s² (clipped to the config's action range by the step).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{ensure, Context};
use headway_io::events::{read_events, Event};
use headway_rl::env::{CarFollowingEnv, Obs, Step};
use headway_rl::td3::{normalise_obs, Td3Config, OBS_DIM};
use headway_rl::trainer::{EventSources, TrainingEvents};
use headway_sim::leaders::noise::LeaderNoiseConfig;
use headway_sim::leaders::ou::training_windows;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::value_error;

/// The events an environment draws from, and the config it runs.
///
/// `leaders`: `"train"` (what `headway train` trains on: the NGSIM training
/// events of the split, then the config's OU windows and steady phases),
/// `"ngsim"` (the NGSIM training events alone), `"ou"` (the OU windows
/// alone) or the path of an events CSV (its events alone).
fn episodes(
    config: Option<&Path>,
    leaders: &str,
    data: Option<&Path>,
    split_seed: u64,
) -> anyhow::Result<(Arc<Vec<Event>>, Td3Config)> {
    let cfg = match config {
        Some(p) => Td3Config::load(p)?,
        None => Td3Config::default(),
    };
    let events = match leaders {
        "train" | "ngsim" => {
            let sources = EventSources {
                data,
                split_seed,
                ..EventSources::default()
            };
            let mut ev = TrainingEvents::load(&sources, &cfg)?;
            if leaders == "ngsim" {
                ev.train.truncate(ev.ngsim_train);
            }
            ev.train
        }
        "ou" => {
            let w = training_windows(&cfg.ou_training).context("leaders='ou'")?;
            ensure!(
                !w.is_empty(),
                "leaders='ou': the config's ou_training makes no OU windows"
            );
            w
        }
        path => read_events(Path::new(path)).with_context(|| format!("leaders='{path}'"))?,
    };
    Ok((Arc::new(events), cfg))
}

/// A checked fixed time gap.
fn fixed_time_gap(time_gap: Option<f64>) -> PyResult<Option<f64>> {
    match time_gap {
        Some(t) if !(t.is_finite() && t > 0.0) => Err(PyValueError::new_err(format!(
            "time_gap must be a positive number of seconds (or None: drawn as in training), got {t}"
        ))),
        t => Ok(t),
    }
}

/// Start an episode: the trainer's start, or with a fixed T the event
/// drawn from `rng` and the leader noise after it.
fn start(
    env: &mut CarFollowingEnv,
    noise: &LeaderNoiseConfig,
    time_gap_s: Option<f64>,
    rng: &mut ChaCha8Rng,
) -> Obs {
    match time_gap_s {
        None => env.reset_episode(noise, rng),
        Some(t) => {
            let event = rng.random_range(0..env.events().len());
            let obs = env.reset_to(event, t);
            if noise.enabled() {
                env.perturb_leader(noise, rng)
            } else {
                obs
            }
        }
    }
}

/// The normalisation of a config.
#[derive(Debug, Clone, Copy)]
struct Norm {
    offset: [f32; OBS_DIM],
    scale: [f32; OBS_DIM],
}

impl Norm {
    fn of(cfg: &Td3Config) -> Self {
        Self {
            offset: cfg.obs_offset,
            scale: cfg.obs_scale,
        }
    }

    fn apply(&self, obs: &Obs) -> [f32; OBS_DIM] {
        normalise_obs(&self.offset, &self.scale, &obs.to_array())
    }
}

/// What one environment and a vector of them share: the config, how an
/// episode starts and how the observation is normalised.
struct Common {
    cfg: Td3Config,
    noise: LeaderNoiseConfig,
    time_gap_s: Option<f64>,
    norm: Norm,
}

impl Common {
    /// The config and events of the constructor's arguments, and an
    /// environment over those events.
    fn new(
        config: Option<PathBuf>,
        leaders: &str,
        time_gap: Option<f64>,
        data: Option<PathBuf>,
        split_seed: u64,
    ) -> PyResult<(Self, CarFollowingEnv)> {
        let time_gap_s = fixed_time_gap(time_gap)?;
        let (events, cfg) = episodes(config.as_deref(), leaders, data.as_deref(), split_seed)
            .map_err(value_error)?;
        let env = CarFollowingEnv::shared(events, cfg.env.clone()).map_err(value_error)?;
        let common = Self {
            noise: cfg.leader_noise.clone(),
            time_gap_s,
            norm: Norm::of(&cfg),
            cfg,
        };
        Ok((common, env))
    }

    /// Start an episode of `env`.
    fn start(&self, env: &mut CarFollowingEnv, rng: &mut ChaCha8Rng) -> Obs {
        start(env, &self.noise, self.time_gap_s, rng)
    }

    /// The action range `(a_min, a_max)`, m/s².
    fn action_range(&self) -> (f64, f64) {
        let r = &self.cfg.env.reward;
        (r.accel_min_mps2, r.accel_max_mps2)
    }
}

/// Every reward term of a step and what the step measured, as `info`.
fn step_info<'py>(py: Python<'py>, s: &Step) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let r = &s.reward;
    for (k, v) in [
        ("ttc_s", r.ttc_s),
        ("f_ttc", r.f_ttc),
        ("f_eff", r.f_eff),
        ("f_jerk", r.f_jerk),
        ("f_speed", r.f_speed),
        ("f_fuel", r.f_fuel),
        ("f_cth", r.f_cth),
        ("f_gap", r.f_gap),
        ("reward", r.total),
        ("accel_mps2", s.accel_mps2),
        ("jerk_mps3", s.jerk_mps3),
        ("fuel_l", s.fuel_l),
        ("distance_m", s.distance_m),
    ] {
        d.set_item(k, v)?;
    }
    d.set_item("collision", r.collision)?;
    Ok(d)
}

/// One environment of `headway train` (the gymnasium class
/// `headway.CarFollowingEnv` wraps it).
#[pyclass(module = "headway._headway")]
pub struct Env {
    env: CarFollowingEnv,
    common: Common,
    rng: ChaCha8Rng,
    /// An episode is running (reset called, not yet ended).
    running: bool,
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (config=None, leaders="train", time_gap=None, seed=0, data=None, split_seed=1))]
    fn new(
        config: Option<PathBuf>,
        leaders: &str,
        time_gap: Option<f64>,
        seed: u64,
        data: Option<PathBuf>,
        split_seed: u64,
    ) -> PyResult<Self> {
        let (common, env) = Common::new(config, leaders, time_gap, data, split_seed)?;
        Ok(Self {
            env,
            common,
            rng: ChaCha8Rng::seed_from_u64(seed),
            running: false,
        })
    }

    /// Start an episode (re-seeding first when `seed` is given): the
    /// normalised observation and `{"event", "event_id", "time_gap_s"}`.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let obs = self.common.start(&mut self.env, &mut self.rng);
        self.running = true;
        let info = PyDict::new(py);
        let e = self.env.event_index();
        info.set_item("event", e)?;
        info.set_item("event_id", &self.env.events()[e].id)?;
        info.set_item("time_gap_s", obs.time_gap_s)?;
        Ok((self.common.norm.apply(&obs).to_vec().into_pyarray(py), info))
    }

    /// Apply `accel` (m/s²) for one step: `(obs, reward, terminated,
    /// truncated, info)` with every reward term in `info`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        accel: f64,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        if !self.running {
            return Err(PyValueError::new_err(
                "step() before reset(), or after the episode ended: call reset()",
            ));
        }
        if !accel.is_finite() {
            return Err(PyValueError::new_err(format!(
                "the action must be a finite acceleration in m/s², got {accel}"
            )));
        }
        let s = self.env.step(accel);
        self.running = !(s.terminated || s.truncated);
        let obs = self.common.norm.apply(&s.obs).to_vec().into_pyarray(py);
        Ok((
            obs,
            s.reward.total,
            s.terminated,
            s.truncated,
            step_info(py, &s)?,
        ))
    }

    /// The current state `(v, Δv, S, T)` in SI units (not normalised).
    fn raw_obs(&self) -> [f64; OBS_DIM] {
        self.env.obs().to_array()
    }

    /// Number of events episodes are drawn from.
    #[getter]
    fn n_events(&self) -> usize {
        self.env.events().len()
    }

    /// The action range `(a_min, a_max)`, m/s².
    #[getter]
    fn action_range(&self) -> (f64, f64) {
        self.common.action_range()
    }

    /// The time step, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.common.cfg.env.reward.dt_s
    }

    /// The time gaps a drawn T comes from, s.
    #[getter]
    fn time_gaps(&self) -> Vec<f64> {
        self.common.cfg.env.time_gaps_s.clone()
    }

    /// The normalisation `(offset, scale)` of `(v, Δv, S, T)`.
    #[getter]
    fn obs_normalisation(&self) -> ([f32; OBS_DIM], [f32; OBS_DIM]) {
        (self.common.norm.offset, self.common.norm.scale)
    }
}

/// `n` environments of `headway train` stepped in one call, each with its
/// own random stream (`seed`, stream `i`), auto-reset in the same step.
#[pyclass(module = "headway._headway")]
pub struct VecEnv {
    envs: Vec<CarFollowingEnv>,
    rngs: Vec<ChaCha8Rng>,
    common: Common,
    started: bool,
}

/// Environment `i`'s random stream of `seed`.
fn stream(seed: u64, i: usize) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(i as u64);
    r
}

impl VecEnv {
    fn obs_array<'py>(&self, py: Python<'py>, rows: Vec<f32>) -> Bound<'py, PyArray2<f32>> {
        Array2::from_shape_vec((self.envs.len(), OBS_DIM), rows)
            .expect("one row of OBS_DIM per environment")
            .into_pyarray(py)
    }
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (num_envs, config=None, leaders="train", time_gap=None, seed=0, data=None, split_seed=1))]
    fn new(
        num_envs: usize,
        config: Option<PathBuf>,
        leaders: &str,
        time_gap: Option<f64>,
        seed: u64,
        data: Option<PathBuf>,
        split_seed: u64,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        let (common, first) = Common::new(config, leaders, time_gap, data, split_seed)?;
        Ok(Self {
            envs: vec![first; num_envs],
            rngs: (0..num_envs).map(|i| stream(seed, i)).collect(),
            common,
            started: false,
        })
    }

    /// Start every environment (re-seeding first when `seed` is given):
    /// observations `(n, 4)` and `{"event": (n,), "time_gap_s": (n,)}`.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyDict>)> {
        if let Some(s) = seed {
            self.rngs = (0..self.envs.len()).map(|i| stream(s, i)).collect();
        }
        let mut rows = Vec::with_capacity(self.envs.len() * OBS_DIM);
        let (mut events, mut gaps) = (Vec::new(), Vec::new());
        for (env, rng) in self.envs.iter_mut().zip(&mut self.rngs) {
            let o = self.common.start(env, rng);
            rows.extend_from_slice(&self.common.norm.apply(&o));
            events.push(env.event_index() as i64);
            gaps.push(o.time_gap_s);
        }
        self.started = true;
        let info = PyDict::new(py);
        info.set_item("event", events.into_pyarray(py))?;
        info.set_item("time_gap_s", gaps.into_pyarray(py))?;
        Ok((self.obs_array(py, rows), info))
    }

    /// Step every environment with `actions[i]` (m/s², float32, shape
    /// `(n,)`): `(obs, rewards, terminated, truncated, info)`. An
    /// environment whose episode ended is reset at once: its row of `obs`
    /// is the new episode's first observation, and `info` holds the last
    /// one in `"final_obs"` (rows where `"_final_obs"` is true), present
    /// only when some episode ended.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        if !self.started {
            return Err(PyValueError::new_err("step() before reset(): call reset()"));
        }
        let n = self.envs.len();
        let a = actions.as_slice()?;
        if a.len() != n {
            return Err(PyValueError::new_err(format!(
                "actions has {} entries, the vector has {n} environments",
                a.len()
            )));
        }
        let mut rows = Vec::with_capacity(n * OBS_DIM);
        let mut rewards = Vec::with_capacity(n);
        let (mut term, mut trunc) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let mut finals: Option<(Vec<f32>, Vec<bool>)> = None;
        for (i, ((env, rng), &ai)) in self.envs.iter_mut().zip(&mut self.rngs).zip(a).enumerate() {
            // A non-finite action holds zero rather than poisoning the state.
            let accel = if ai.is_finite() { f64::from(ai) } else { 0.0 };
            let s = env.step(accel);
            rewards.push(s.reward.total);
            term.push(s.terminated);
            trunc.push(s.truncated);
            let obs = self.common.norm.apply(&s.obs);
            if s.terminated || s.truncated {
                let (f, mask) =
                    finals.get_or_insert_with(|| (vec![0.0; n * OBS_DIM], vec![false; n]));
                f[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(&obs);
                mask[i] = true;
                let o = self.common.start(env, rng);
                rows.extend_from_slice(&self.common.norm.apply(&o));
            } else {
                rows.extend_from_slice(&obs);
            }
        }
        let info = PyDict::new(py);
        if let Some((f, mask)) = finals {
            info.set_item("final_obs", self.obs_array(py, f))?;
            info.set_item("_final_obs", mask.into_pyarray(py))?;
        }
        Ok((
            self.obs_array(py, rows),
            rewards.into_pyarray(py),
            term.into_pyarray(py),
            trunc.into_pyarray(py),
            info,
        ))
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// The action range `(a_min, a_max)`, m/s².
    #[getter]
    fn action_range(&self) -> (f64, f64) {
        self.common.action_range()
    }
}
