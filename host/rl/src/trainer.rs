//! The training run of `headway train` ([`Trainer`]): TD3 on the NGSIM
//! training events and the OU-leader episodes of `ou_training`
//! (`docs/science.md` §1-§2b; see [`crate::td3`]), with periodic
//! validation, the choice of the best actor ([`best_evaluation`]),
//! checkpoints and an exact resume.
//!
//! Writes into the output folder:
//! - `curve.csv`: one row per episode ([`CurveRow`]: reward, every reward
//!   term, length, collided, losses, min TTC, mean |jerk|);
//! - `eval.csv`: the validation evaluation every `eval_every_episodes` ([`EvalRow`]);
//! - `checkpoint.json` + `replay.bin`: everything a resume restores
//!   (weights, targets, Adam moments, counters, both random streams, the
//!   replay buffer), so a resumed run continues exactly as an uninterrupted one;
//! - `actor.json`: the policy (normalisation, weights, output map) with its
//!   `RunInfo` ([`ActorJson`]);
//! - `actor_best.json`: the same for the validation evaluation with the
//!   highest mean reward and no collision ([`best_evaluation`]), rewritten
//!   whenever a new best appears;
//! - `training.json` ([`TrainingSummary`]): config, seed, data, counts,
//!   wall time (and the part in validation), final evaluation, and IDM on
//!   the same validation episodes (a baseline).
//!
//! What needs more than this crate (the ONNX twins of the actor files, the
//! plot of the training curve) the caller writes through
//! [`TrainingOutputs`], called right after the files it goes with.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{anyhow, bail, ensure, Context, Result};
use headway_io::data_dir::Split;
use headway_io::events::{read_events, Event};
use headway_io::output::{OutDir, RunInfo};
use headway_sim::leaders::dataset::{build, DatasetConfig};
use headway_sim::leaders::ou::{self, training_windows, OuConfig};
use headway_sim::leaders::steady::steady_windows;
use headway_sim::models::idm::{idm_accel, IdmParams};
use headway_sim::models::{CarFollowingModel, PolicyInfo};
use headway_sim::platoon::{simulate, PlatoonConfig};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::env::{CarFollowingEnv, EnvConfig};
use crate::model::PolicyModel;
use crate::td3::{
    evaluate, evaluate_with, Checkpoint, EpisodeLog, EvalNoise, EvalSummary,
    PlatoonValidationConfig, Policy, ReplayBuffer, SelectionConfig, Td3, Td3Config,
};

mod selection;
pub use selection::{selection_check, selection_grid, SelectionCheck};

/// Episodes in the rolling window of the training curve (the paper's figure).
pub const ROLLING_WINDOW: usize = 100;

/// What a training run is given (the options of `headway train`).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOptions {
    /// TD3 config (TOML; see `configs/td3.toml`).
    pub config: PathBuf,
    /// Output folder (created if missing).
    pub out: PathBuf,
    /// Folder holding `ngsim-i80/`, used unless `train` is given (`None`:
    /// as [`headway_io::data_dir::resolve`] finds it).
    pub data: Option<PathBuf>,
    /// Training events in the test-set format instead of building them
    /// from the data.
    pub train: Option<PathBuf>,
    /// Validation events in the test-set format (with `train`; none: no
    /// validation).
    pub validation: Option<PathBuf>,
    /// Seed of the train/validation split when building from the data.
    pub split_seed: u64,
    /// Overrides the config's `episodes`.
    pub episodes: Option<u64>,
    /// Overrides the config's `max_steps` (0: no step limit).
    pub steps: Option<u64>,
    /// Overrides the config's `seed`.
    pub seed: Option<u64>,
    /// Continue from `out/checkpoint.json` and `out/replay.bin`.
    pub resume: bool,
}

/// The outputs of a training run that need more than this crate, written
/// by the caller right after the files they go with. Both do nothing by
/// default (`()` writes nothing more).
pub trait TrainingOutputs {
    /// `{stem}.json` (`actor` or `actor_best`) was just written with `policy`.
    fn actor_written(&mut self, _out: &OutDir, _stem: &str, _policy: &Policy) -> Result<()> {
        Ok(())
    }

    /// `curve.csv` (and `eval.csv`) were just written with `curve`.
    fn curve_written(&mut self, _out: &OutDir, _curve: &[CurveRow]) -> Result<()> {
        Ok(())
    }
}

impl TrainingOutputs for () {}

/// One row of `curve.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveRow {
    /// Episode (1-based).
    pub episode: u64,
    /// Environment steps after the episode.
    pub env_steps: u64,
    /// Index of the training event.
    pub event: usize,
    /// T, s.
    pub time_gap_s: f64,
    /// Σ r.
    pub reward: f64,
    /// Σ f_TTC.
    pub f_ttc: f64,
    /// Σ f_Eff.
    pub f_eff: f64,
    /// Σ f_Jerk.
    pub f_jerk: f64,
    /// Σ f_Speed.
    pub f_speed: f64,
    /// Σ f_Fuel.
    pub f_fuel: f64,
    /// Σ f_Cth (absent in older curves: 0).
    #[serde(default)]
    pub f_cth: f64,
    /// Σ f_Gap (absent in older curves: 0).
    #[serde(default)]
    pub f_gap: f64,
    /// Steps.
    pub length: usize,
    /// Ended in a collision.
    pub collided: bool,
    /// Mean critic MSE over the episode's updates (empty during the warm-up).
    pub critic_loss: Option<f64>,
    /// Mean actor loss (empty when none).
    pub actor_loss: Option<f64>,
    /// Smallest TTC, s (empty: never closing in).
    pub min_ttc_s: Option<f64>,
    /// Mean |jerk|, m/s³.
    pub mean_abs_jerk: f64,
}

impl CurveRow {
    /// The row of one training episode.
    pub fn of(l: &EpisodeLog) -> Self {
        let fin = |x: f64| x.is_finite().then_some(x);
        let s = &l.stats;
        Self {
            episode: l.episode,
            env_steps: l.env_steps,
            event: l.event,
            time_gap_s: l.time_gap_s,
            reward: s.reward,
            f_ttc: s.f_ttc,
            f_eff: s.f_eff,
            f_jerk: s.f_jerk,
            f_speed: s.f_speed,
            f_fuel: s.f_fuel,
            f_cth: s.f_cth,
            f_gap: s.f_gap,
            length: s.length,
            collided: s.collided,
            critic_loss: fin(l.critic_loss),
            actor_loss: fin(l.actor_loss),
            min_ttc_s: fin(s.min_ttc_s),
            mean_abs_jerk: s.mean_abs_jerk(),
        }
    }
}

/// One row of `eval.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    /// Episode after which the evaluation ran.
    pub episode: u64,
    /// Validation episodes (events × T).
    pub episodes: usize,
    /// Mean episode reward.
    pub mean_reward: f64,
    /// Collisions.
    pub collisions: usize,
    /// Smallest TTC, s (empty: never closing in).
    pub min_ttc_s: Option<f64>,
    /// Smallest gap, m.
    pub min_gap_m: f64,
    /// Mean |jerk|, m/s³.
    pub mean_abs_jerk: f64,
    /// Collisions in the validation platoons (empty: not run).
    #[serde(default)]
    pub platoon_collisions: Option<usize>,
    /// Failing rows of the selection's characterisation (empty: not run;
    /// [`selection_check`]).
    #[serde(default)]
    pub selection_failures: Option<usize>,
    /// Its largest steady-state gap error |S − S*|/S* (empty: not run).
    #[serde(default)]
    pub steady_max_rel_error: Option<f64>,
}

impl EvalRow {
    /// The row of a validation [`evaluate`] after `episode` episodes.
    pub fn of(
        episode: u64,
        e: &EvalSummary,
        platoon_collisions: Option<usize>,
        check: Option<&SelectionCheck>,
    ) -> Result<Self> {
        Ok(Self {
            platoon_collisions,
            selection_failures: check.map(|c| c.failures),
            steady_max_rel_error: check.map(|c| c.steady_max_rel_error),
            episode,
            episodes: e.episodes,
            mean_reward: e
                .mean_reward
                .ok_or_else(|| anyhow!("a validation summary without a mean reward"))?,
            collisions: e.collisions,
            min_ttc_s: e.min_ttc_s,
            min_gap_m: e.min_gap_m,
            mean_abs_jerk: e.mean_abs_jerk,
        })
    }
}

/// `actor.json` and `actor_best.json`: the policy and its provenance.
#[derive(Debug, Serialize, Deserialize)]
pub struct ActorJson {
    /// Provenance (config, seed, version).
    pub run: RunInfo,
    /// Episodes trained.
    pub episodes: u64,
    /// Environment steps trained.
    pub env_steps: u64,
    /// The policy.
    pub policy: Policy,
}

/// `training.json`: what a training run did.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// Provenance (the config with the overrides, the seed, the version).
    pub run: RunInfo,
    /// Where the events came from.
    pub data: String,
    /// Training events.
    pub train_events: usize,
    /// Of which from NGSIM (the rest are OU-leader windows, config
    /// `ou_training`, and steady-phase episodes, `steady_training`).
    pub ngsim_train_events: usize,
    /// Validation events.
    pub validation_events: usize,
    /// Episodes trained.
    pub episodes: u64,
    /// Environment steps trained.
    pub env_steps: u64,
    /// Critic updates done.
    pub updates: u64,
    /// Wall time of this process, s (a resumed run counts from its resume).
    pub wall_s: f64,
    /// Of `wall_s`, the time spent in validation (the periodic evaluations
    /// and the final one, platoons included); this process only, like `wall_s`.
    pub validation_s: f64,
    /// The episode a resumed run started from.
    pub resumed_from_episode: Option<u64>,
    /// The evaluation whose actor is in `actor_best.json` (see [`best_evaluation`]).
    pub best_validation_episode: Option<u64>,
    /// IDM on the validation events ([`idm_validation`]).
    pub idm_validation: Option<EvalSummary>,
    /// The validation evaluation of the final actor.
    pub final_eval: Option<EvalRow>,
}

impl fmt::Display for TrainingSummary {
    /// The lines `headway train` ends with.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "trained {} episodes, {} steps, {} updates in {:.1} s, of which {:.1} s validation ({} training, {} validation events)",
            self.episodes,
            self.env_steps,
            self.updates,
            self.wall_s,
            self.validation_s,
            self.train_events,
            self.validation_events
        )?;
        if let Some(e) = &self.final_eval {
            write!(
                f,
                "\nvalidation: mean reward {:.1}, collisions {}/{}, min TTC {}, min gap {:.2} m, mean |jerk| {:.3} m/s³",
                e.mean_reward,
                e.collisions,
                e.episodes,
                seconds(e.min_ttc_s),
                e.min_gap_m,
                e.mean_abs_jerk
            )?;
        }
        Ok(())
    }
}

/// `1.23 s`, or `–` when there is none (a TTC never closing in).
fn seconds(t: Option<f64>) -> String {
    t.map_or("–".into(), |t| format!("{t:.2} s"))
}

/// The normalised rolling reward (the paper's training figure): rolling
/// mean over `window` episodes of the per-step reward, min-max scaled to [0, 1].
///
/// ```
/// let rows = [(10.0, 10), (20.0, 10), (30.0, 10)];
/// // Per-step rewards 1, 2, 3; rolling means over 2: 1, 1.5, 2.5; scaled: 0, 1/3, 1.
/// let c = headway_rl::trainer::normalised_rolling_reward(&rows, 2);
/// assert_eq!(c[0], (1.0, 0.0));
/// assert!((c[1].1 - 1.0 / 3.0).abs() < 1e-12);
/// assert_eq!(c[2], (3.0, 1.0));
/// ```
pub fn normalised_rolling_reward(rows: &[(f64, usize)], window: usize) -> Vec<(f64, f64)> {
    let per_step: Vec<f64> = rows.iter().map(|(r, n)| r / (*n).max(1) as f64).collect();
    let mut out = Vec::with_capacity(per_step.len());
    let mut sum = 0.0;
    for i in 0..per_step.len() {
        sum += per_step[i];
        if i >= window {
            sum -= per_step[i - window];
        }
        out.push(((i + 1) as f64, sum / (i + 1).min(window) as f64));
    }
    let lo = out.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let hi = out.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    out.into_iter().map(|(x, y)| (x, (y - lo) / span)).collect()
}

/// Read back a CSV written by an earlier run (for a resume); none when
/// the file does not exist.
pub fn read_rows<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut rows = Vec::new();
    for (i, rec) in r.deserialize().enumerate() {
        rows.push(rec.with_context(|| format!("{}, line {}", path.display(), i + 2))?);
    }
    Ok(rows)
}

/// The validation evaluation whose actor `actor_best.json` holds
/// \[choice]: the highest validation mean reward among evaluations with no
/// collision, in the validation episodes or platoons (the first one on a
/// tie). TD3's deterministic policy drifts between evaluations (validation
/// mean |jerk| moved between 0.2 and 0.9 m/s³ from one evaluation to the
/// next), so the shipped actor is chosen on the validation events, never on
/// the test events. The rule does not look at jerk: the 2000-episode recipe
/// kept an actor with 2.5 times IDM's jerk on the test events. Requiring
/// less jerk than IDM on the validation episodes ([`idm_validation`]: 0.235
/// m/s³) would have rejected the shipped actor too (0.239 there, though
/// below IDM on every test T; `docs/decisions/0002-training-recipe.md`).
///
/// With `selection` ([`SelectionConfig`]): among the
/// collision-free evaluations, those with the fewest failing rows of the
/// selection's characterisation ([`selection_check`]; an evaluation
/// without one counts as failing everything), then the lowest validation
/// mean |jerk| (`prefer_low_jerk`) or the highest reward; the first one on
/// a tie. `SelectionConfig::default()` is the reward-only rule.
///
/// ```
/// use headway_rl::td3::SelectionConfig;
/// use headway_rl::trainer::{best_evaluation, EvalRow};
/// let row = |episode, mean_reward, collisions, failures| EvalRow {
///     episode, episodes: 3, mean_reward, collisions, min_ttc_s: None,
///     min_gap_m: 1.0, mean_abs_jerk: 0.1, platoon_collisions: Some(0),
///     selection_failures: Some(failures), steady_max_rel_error: None,
/// };
/// let evals = [row(50, 800.0, 0, 1), row(100, 950.0, 2, 0), row(150, 850.0, 0, 4)];
/// let best = |rule| best_evaluation(&evals, &rule).map(|b| b.episode);
/// assert_eq!(best(SelectionConfig::default()), Some(150));
/// assert_eq!(best(SelectionConfig { characterize: true, prefer_low_jerk: true, ..Default::default() }), Some(50));
/// ```
pub fn best_evaluation<'a>(
    evals: &'a [EvalRow],
    selection: &SelectionConfig,
) -> Option<&'a EvalRow> {
    let better = |e: &EvalRow, b: &EvalRow| -> bool {
        if selection.characterize {
            let (fe, fb) = (
                e.selection_failures.unwrap_or(usize::MAX),
                b.selection_failures.unwrap_or(usize::MAX),
            );
            if fe != fb {
                return fe < fb;
            }
        }
        if selection.prefer_low_jerk {
            e.mean_abs_jerk < b.mean_abs_jerk
        } else {
            e.mean_reward > b.mean_reward
        }
    };
    evals
        .iter()
        .filter(|e| e.collisions == 0 && e.platoon_collisions.unwrap_or(0) == 0)
        .fold(None, |best: Option<&EvalRow>, e| match best {
            Some(b) if !better(e, b) => Some(b),
            _ => Some(e),
        })
}

/// IDM (`IdmParams::spec()`, within the action range) on the
/// validation episodes, with the same leader noise: the baseline the
/// validation figures are read against (`training.json`, the log).
pub fn idm_validation(
    validation: &[Event],
    env: &EnvConfig,
    time_gaps_s: &[f64],
    noise: Option<EvalNoise<'_>>,
) -> Result<EvalSummary> {
    let p = IdmParams::spec();
    let info = PolicyInfo {
        kind: "idm".into(),
        path: None,
        detail: serde_json::json!({ "idm_set": "spec", "idm": p }),
    };
    evaluate_with(info, validation, env, time_gaps_s, noise, |o| {
        idm_accel(&p, o.speed_mps, o.rel_speed_mps, o.gap_m, o.time_gap_s)
    })
    .context("IDM on the validation events")
}

/// The validation platoons ([`PlatoonValidationConfig`]): one per T of
/// `time_gaps_s` behind the same OU leader, drawn once per run.
struct ValidationPlatoons {
    cfg: PlatoonValidationConfig,
    time_gaps_s: Vec<f64>,
    leader: ou::OuLeader,
}

impl ValidationPlatoons {
    /// The platoons of `cfg`; `None` when switched off (no followers).
    fn new(cfg: &PlatoonValidationConfig, time_gaps_s: &[f64]) -> Result<Option<Self>> {
        if cfg.followers == 0 {
            return Ok(None);
        }
        let ou_cfg = OuConfig {
            total_s: cfg.duration_s,
            ..OuConfig::default()
        };
        let leader =
            ou::generate(&ou_cfg, cfg.seed).context("the validation platoon's OU leader")?;
        Ok(Some(Self {
            cfg: cfg.clone(),
            time_gaps_s: time_gaps_s.to_vec(),
            leader,
        }))
    }

    /// Collisions of `policy` over all the platoons.
    fn collisions(&self, policy: &Policy) -> Result<usize> {
        let shared = Arc::new(policy.clone());
        let mut n = 0;
        for &t in &self.time_gaps_s {
            let platoon = PlatoonConfig::uniform(self.cfg.followers, t, self.cfg.seed);
            let mut model = PolicyModel::new(shared.clone());
            let mut models: [&mut dyn CarFollowingModel; 1] = [&mut model];
            n += simulate(&platoon, &self.leader.leader, &mut models)
                .with_context(|| format!("validation platoon at T = {t} s"))?
                .collisions
                .len();
        }
        Ok(n)
    }
}

/// The training and validation events of a run: what `headway train`'s
/// environment draws its episodes from (the Python environment uses the
/// same).
#[derive(Debug, Clone)]
pub struct TrainingEvents {
    /// NGSIM training events, then the OU-leader windows and the
    /// steady-phase episodes.
    pub train: Vec<Event>,
    /// Of `train`, the NGSIM ones (the first `ngsim_train`).
    pub ngsim_train: usize,
    /// The validation events.
    pub validation: Vec<Event>,
    /// Where they came from (`training.json`'s `data`).
    pub source: String,
}

/// Where a run's events come from: event files, or the data folder's
/// split (the event options of [`TrainOptions`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct EventSources<'a> {
    /// Training events in the test-set format (`--train`).
    pub train: Option<&'a Path>,
    /// Validation events (`--validation`, with `train` only).
    pub validation: Option<&'a Path>,
    /// The data folder (`--data`; none: the default folder).
    pub data: Option<&'a Path>,
    /// Seed of the train/validation split built from the data.
    pub split_seed: u64,
}

impl TrainOptions {
    /// The options that say where the events come from.
    pub fn sources(&self) -> EventSources<'_> {
        EventSources {
            train: self.train.as_deref(),
            validation: self.validation.as_deref(),
            data: self.data.as_deref(),
            split_seed: self.split_seed,
        }
    }
}

impl TrainingEvents {
    /// From the files of `opts` (`train`, `validation`), or built from the
    /// data folder (`data`, `split_seed`); then the OU-leader windows of
    /// `cfg.ou_training` and the steady phases of `cfg.steady_training`.
    pub fn load(opts: &EventSources<'_>, cfg: &Td3Config) -> Result<Self> {
        let (mut train, validation, source) = match opts.train {
            Some(path) => {
                let train = read_events(path)
                    .with_context(|| format!("reading --train {}", path.display()))?;
                let validation = match opts.validation {
                    Some(p) => read_events(p)
                        .with_context(|| format!("reading --validation {}", p.display()))?,
                    None => Vec::new(),
                };
                (train, validation, path.display().to_string())
            }
            None => {
                if opts.validation.is_some() {
                    bail!("--validation needs --train (without --train both sets are built from the data)");
                }
                let data = headway_io::data_dir::resolve(opts.data)?;
                let split = Split::of(&data, opts.split_seed);
                if headway_io::data_dir::teryzh_pairs(&data).is_dir() {
                    let bar = ProgressBar::new(0);
                    bar.set_style(
                        ProgressStyle::with_template(
                            "building the training set: duplicate search {bar:40} {pos}/{len} [{elapsed}]",
                        )
                        .context("progress bar template")?,
                    );
                    let ds = build(&data, &DatasetConfig::default(), opts.split_seed, &bar)?;
                    bar.finish_and_clear();
                    let source = format!("{} (split seed {})", data.display(), opts.split_seed);
                    (ds.train, ds.validation, source)
                } else if split.exists() {
                    let train = read_events(&split.train)?;
                    let validation = read_events(&split.validation)?;
                    (train, validation, split.dir.display().to_string())
                } else {
                    bail!(
                        "no training data in {}: neither the TeRyZh pairs ({}) nor the split with seed {} ({}); \
                         `headway data pack` writes a split from the pairs",
                        data.display(),
                        headway_io::data_dir::teryzh_pairs(&data).display(),
                        opts.split_seed,
                        split.dir.display()
                    );
                }
            }
        };
        ensure!(!train.is_empty(), "no training events in {source}");
        let ngsim_train = train.len();
        train.extend(training_windows(&cfg.ou_training).context("config ou_training")?);
        train.extend(steady_windows(&cfg.steady_training).context("config steady_training")?);
        Ok(Self {
            train,
            ngsim_train,
            validation,
            source,
        })
    }
}

/// A training run: the learner, its environment, the validation set-up and
/// the rows written so far. [`Trainer::new`] starts it fresh or resumes
/// it; [`Trainer::run`] is the training loop.
pub struct Trainer {
    started: Instant,
    cfg: Td3Config,
    out: OutDir,
    events: TrainingEvents,
    env: CarFollowingEnv,
    td3: Td3,
    curve: Vec<CurveRow>,
    evals: Vec<EvalRow>,
    resumed_from_episode: Option<u64>,
    platoons: Option<ValidationPlatoons>,
    /// Seconds spent in validation by this process.
    validation_s: f64,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Trainer")
            .field("out", &self.out.path())
            .field("episodes", &self.td3.episodes)
            .finish_non_exhaustive()
    }
}

impl Trainer {
    /// Read the config (with the overrides of `opts`), create the output
    /// folder, load the events and start a fresh learner, or with
    /// `opts.resume` the one of `checkpoint.json` and `replay.bin` there
    /// (its config must be this one but for `episodes` and `max_steps`).
    pub fn new(opts: &TrainOptions) -> Result<Self> {
        let started = Instant::now();
        let mut cfg = Td3Config::load(&opts.config)?;
        if let Some(e) = opts.episodes {
            cfg.episodes = e;
        }
        if let Some(s) = opts.steps {
            cfg.max_steps = s;
        }
        if let Some(s) = opts.seed {
            cfg.seed = s;
        }
        ensure!(cfg.episodes > 0, "--episodes / episodes must be positive");
        let out = OutDir::create(&opts.out)?;
        let events = TrainingEvents::load(&opts.sources(), &cfg)?;
        let env = CarFollowingEnv::new(events.train.clone(), cfg.env.clone())
            .context("training events")?;
        let platoons = ValidationPlatoons::new(&cfg.platoon_validation, &cfg.env.time_gaps_s)?;
        let (td3, curve, evals, resumed_from_episode) = if opts.resume {
            let (td3, curve, evals) = resume(&out, &cfg)?;
            let episodes = td3.episodes;
            (td3, curve, evals, Some(episodes))
        } else {
            (Td3::new(cfg.clone())?, Vec::new(), Vec::new(), None)
        };
        Ok(Self {
            started,
            cfg,
            out,
            events,
            env,
            td3,
            curve,
            evals,
            resumed_from_episode,
            platoons,
            validation_s: 0.0,
        })
    }

    /// Train until `episodes` (or `max_steps`), validating every
    /// `eval_every_episodes` and checkpointing every
    /// `checkpoint_every_episodes`; then validate once more and write the
    /// final checkpoint, curve, `actor.json` and `training.json`.
    /// `outputs` writes what goes with the actor files and the curve.
    pub fn run(mut self, outputs: &mut dyn TrainingOutputs) -> Result<TrainingSummary> {
        let bar = ProgressBar::new(self.cfg.episodes);
        bar.set_position(self.td3.episodes);
        bar.set_style(
            ProgressStyle::with_template("{bar:30} ep {pos}/{len} {msg} [{elapsed} < {eta}]")
                .context("progress bar template")?,
        );
        let idm = self.idm_baseline(&bar)?;
        let cfg = self.cfg.clone();
        while self.td3.episodes < cfg.episodes
            && (cfg.max_steps == 0 || self.td3.env_steps < cfg.max_steps)
        {
            let log = self.td3.run_episode(&mut self.env);
            self.curve.push(CurveRow::of(&log));
            bar.set_position(self.td3.episodes);
            bar.set_message(format!(
                "steps {} reward {:.1} (rolling {:.1})",
                self.td3.env_steps,
                log.stats.reward,
                self.rolling_reward()
            ));
            if is_due(self.td3.episodes, cfg.eval_every_episodes) {
                if let Some(row) = self.validate()? {
                    log_line(&bar, validation_line(&row));
                    self.evals.push(row);
                    let best = best_evaluation(&self.evals, &cfg.selection);
                    if best.map(|b| b.episode) == Some(self.td3.episodes) {
                        self.write_actor("actor_best", outputs)?;
                    }
                }
            }
            if is_due(self.td3.episodes, cfg.checkpoint_every_episodes) {
                self.write_checkpoint()?;
                self.write_curve(outputs)?;
            }
        }
        bar.finish_and_clear();

        let final_eval = self.validate()?;
        self.write_checkpoint()?;
        self.write_curve(outputs)?;
        self.write_actor("actor", outputs)?;
        let summary = TrainingSummary {
            run: self.run_info()?,
            data: self.events.source.clone(),
            train_events: self.events.train.len(),
            ngsim_train_events: self.events.ngsim_train,
            validation_events: self.events.validation.len(),
            episodes: self.td3.episodes,
            env_steps: self.td3.env_steps,
            updates: self.td3.updates,
            wall_s: self.started.elapsed().as_secs_f64(),
            validation_s: self.validation_s,
            resumed_from_episode: self.resumed_from_episode,
            best_validation_episode: best_evaluation(&self.evals, &self.cfg.selection)
                .map(|b| b.episode),
            idm_validation: idm,
            final_eval,
        };
        self.out.write_json("training.json", &summary)?;
        Ok(summary)
    }

    /// The mean reward of the last [`ROLLING_WINDOW`] episodes.
    fn rolling_reward(&self) -> f64 {
        let tail = &self.curve[self.curve.len().saturating_sub(ROLLING_WINDOW)..];
        tail.iter().map(|r| r.reward).sum::<f64>() / tail.len().max(1) as f64
    }

    /// The leader noise of the validation episodes: the training noise, the
    /// same draws at every evaluation, so that the selected actor is the
    /// one that copes with noisy leaders.
    fn validation_noise(&self) -> Option<EvalNoise<'_>> {
        self.cfg.leader_noise.enabled().then_some(EvalNoise {
            noise: &self.cfg.leader_noise,
            seed: self.cfg.seed,
        })
    }

    /// [`idm_validation`], logged; `None` without validation events.
    fn idm_baseline(&self, bar: &ProgressBar) -> Result<Option<EvalSummary>> {
        if self.events.validation.is_empty() {
            return Ok(None);
        }
        let env = &self.cfg.env;
        let noise = self.validation_noise();
        let s = idm_validation(&self.events.validation, env, &env.time_gaps_s, noise)?;
        log_line(
            bar,
            format!(
                "IDM on the validation events: mean reward {:.1}, collisions {}/{}, min TTC {}, mean |jerk| {:.3} m/s³",
                s.mean_reward.unwrap_or(f64::NAN),
                s.collisions,
                s.episodes,
                seconds(s.min_ttc_s),
                s.mean_abs_jerk
            ),
        );
        Ok(Some(s))
    }

    /// The current actor on the validation events and platoons (timed
    /// into `validation_s`); `None` without validation events.
    fn validate(&mut self) -> Result<Option<EvalRow>> {
        if self.events.validation.is_empty() {
            return Ok(None);
        }
        let t0 = Instant::now();
        let env = &self.cfg.env;
        let actor = &self.td3.actor;
        let noise = self.validation_noise();
        let e = evaluate(actor, &self.events.validation, env, &env.time_gaps_s, noise)?;
        let platoon_collisions = self
            .platoons
            .as_ref()
            .map(|p| p.collisions(actor))
            .transpose()?;
        let check = self
            .cfg
            .selection
            .characterize
            .then(|| selection_check(actor, &self.cfg.selection))
            .transpose()?;
        self.validation_s += t0.elapsed().as_secs_f64();
        EvalRow::of(self.td3.episodes, &e, platoon_collisions, check.as_ref()).map(Some)
    }

    /// Provenance of the run's JSON files.
    fn run_info(&self) -> Result<RunInfo> {
        let config = serde_json::to_value(&self.cfg).context("serialising the config")?;
        Ok(RunInfo::new("train", Some(self.cfg.seed), config))
    }

    /// `{stem}.json` with the current actor, then what `outputs` adds.
    fn write_actor(&self, stem: &str, outputs: &mut dyn TrainingOutputs) -> Result<()> {
        let actor = ActorJson {
            run: self.run_info()?,
            episodes: self.td3.episodes,
            env_steps: self.td3.env_steps,
            policy: self.td3.actor.clone(),
        };
        self.out.write_json(&format!("{stem}.json"), &actor)?;
        outputs.actor_written(&self.out, stem, &self.td3.actor)
    }

    /// `checkpoint.json` and `replay.bin` (replay first, JSON last).
    fn write_checkpoint(&self) -> Result<()> {
        self.out
            .write_bytes("replay.bin", &self.td3.buffer.to_bytes())?;
        self.out
            .write_json("checkpoint.json", &self.td3.checkpoint())?;
        Ok(())
    }

    /// `curve.csv` and `eval.csv`, then what `outputs` adds.
    fn write_curve(&self, outputs: &mut dyn TrainingOutputs) -> Result<()> {
        self.out.write_csv("curve.csv", &self.curve)?;
        self.out.write_csv("eval.csv", &self.evals)?;
        outputs.curve_written(&self.out, &self.curve)
    }
}

/// The learner of the checkpoint in `out` (`checkpoint.json`,
/// `replay.bin`), whose config must be `cfg` but for `episodes` and
/// `max_steps` (which it takes from `cfg`), with the rows of `curve.csv`
/// and `eval.csv` up to its episode.
fn resume(out: &OutDir, cfg: &Td3Config) -> Result<(Td3, Vec<CurveRow>, Vec<EvalRow>)> {
    let ck_path = out.join("checkpoint.json");
    let text = std::fs::read_to_string(&ck_path)
        .with_context(|| format!("--resume: cannot read {}", ck_path.display()))?;
    let ck: Checkpoint = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a checkpoint", ck_path.display()))?;
    let mut want = ck.cfg.clone();
    want.episodes = cfg.episodes;
    want.max_steps = cfg.max_steps;
    ensure!(
        want == *cfg,
        "--resume: the config differs from the checkpoint's (only episodes and max_steps may change)"
    );
    let rb_path = out.join("replay.bin");
    let bytes = std::fs::read(&rb_path)
        .with_context(|| format!("--resume: cannot read {}", rb_path.display()))?;
    let buffer = ReplayBuffer::from_bytes(&bytes, &rb_path.display().to_string())?;
    let mut td3 = Td3::from_checkpoint(ck, buffer)?;
    td3.cfg.episodes = cfg.episodes;
    td3.cfg.max_steps = cfg.max_steps;
    let mut curve: Vec<CurveRow> = read_rows(&out.join("curve.csv"))?;
    curve.retain(|r| r.episode <= td3.episodes);
    let mut evals: Vec<EvalRow> = read_rows(&out.join("eval.csv"))?;
    evals.retain(|r| r.episode <= td3.episodes);
    Ok((td3, curve, evals))
}

/// Whether something done every `every` episodes (0: never) is due after `episodes`.
fn is_due(episodes: u64, every: u64) -> bool {
    // `%` rather than `is_multiple_of`: the workspace's rust-version is 1.85.
    #[allow(clippy::manual_is_multiple_of)]
    let due = every > 0 && episodes % every == 0;
    due
}

/// The log line of a validation evaluation.
fn validation_line(e: &EvalRow) -> String {
    format!(
        "episode {}: validation mean reward {:.1}, collisions {}/{}, min TTC {}, mean |jerk| {:.3} m/s³, platoon collisions {}{}",
        e.episode,
        e.mean_reward,
        e.collisions,
        e.episodes,
        seconds(e.min_ttc_s),
        e.mean_abs_jerk,
        e.platoon_collisions.map_or("not run".into(), |n| n.to_string()),
        match (e.selection_failures, e.steady_max_rel_error) {
            (Some(f), Some(s)) => format!(
                ", selection: {f} failing rows, steady error <= {:.1} %",
                100.0 * s
            ),
            _ => String::new(),
        }
    )
}

/// Print `line` above the progress bar; a hidden bar (stderr not a
/// terminal) drops `println`, so then it goes to stderr directly.
fn log_line(bar: &ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A collision-free-platoon evaluation row.
    fn eval_row(
        episode: u64,
        mean_reward: f64,
        collisions: usize,
        selection_failures: Option<usize>,
        mean_abs_jerk: f64,
    ) -> EvalRow {
        EvalRow {
            episode,
            episodes: 3,
            mean_reward,
            collisions,
            min_ttc_s: None,
            min_gap_m: 1.0,
            mean_abs_jerk,
            platoon_collisions: Some(0),
            selection_failures,
            steady_max_rel_error: selection_failures.map(|_| 0.0),
        }
    }

    #[test]
    fn best_evaluation_is_the_best_reward_without_collisions() {
        let row = |episode, mean_reward, collisions| {
            eval_row(episode, mean_reward, collisions, None, 0.1)
        };
        let best_evaluation =
            |e: &[EvalRow]| best_evaluation(e, &SelectionConfig::default()).map(|b| b.episode);
        assert!(best_evaluation(&[row(50, 900.0, 1)]).is_none());
        let evals = [
            row(50, 800.0, 0),
            row(100, 950.0, 2),
            row(150, 850.0, 0),
            row(200, 850.0, 0),
        ];
        assert_eq!(best_evaluation(&evals), Some(150));
        // A platoon collision rules an actor out as well.
        let mut evals = evals.to_vec();
        evals[2].platoon_collisions = Some(3);
        assert_eq!(best_evaluation(&evals), Some(200));
    }

    #[test]
    fn the_characterising_rule_prefers_fewer_failures_then_less_jerk() {
        let row = eval_row;
        let evals = [
            row(50, 950.0, 0, Some(3), 0.2),
            row(100, 900.0, 0, Some(1), 0.5),
            row(150, 800.0, 0, Some(1), 0.3),
            row(200, 990.0, 1, Some(0), 0.1),
            row(250, 999.0, 0, None, 0.05),
        ];
        let rule = SelectionConfig {
            characterize: true,
            prefer_low_jerk: true,
            full_platoons: false,
        };
        let best = |r: SelectionConfig| best_evaluation(&evals, &r).map(|b| b.episode);
        assert_eq!(best(rule), Some(150));
        let by_reward = SelectionConfig {
            prefer_low_jerk: false,
            ..rule
        };
        assert_eq!(best(by_reward), Some(100));
        // Jerk alone, without the characterisation.
        let jerk_only = SelectionConfig {
            characterize: false,
            prefer_low_jerk: true,
            full_platoons: false,
        };
        assert_eq!(best(jerk_only), Some(250));
        // The reward-only rule ignores the characterisation and the jerk.
        assert_eq!(best(SelectionConfig::default()), Some(250));
    }

    fn sine_events(dir: &Path) -> PathBuf {
        let n = 151;
        let vl: Vec<f64> = (0..n)
            .map(|i| 12.0 + 2.0 * (i as f64 * 0.05).sin())
            .collect();
        let e = Event {
            id: "1".into(),
            dt: 0.1,
            gap_m: vec![25.0; n],
            follower_speed_mps: vec![12.0; n],
            relative_speed_mps: vl.iter().map(|v| v - 12.0).collect(),
            leader_speed_mps: vl,
        };
        let p = dir.join("ev.csv");
        headway_io::events::write_events(&p, &[e]).unwrap();
        p
    }

    fn options(dir: &Path, cfg: &Path, ev: &Path, episodes: u64, resume: bool) -> TrainOptions {
        TrainOptions {
            config: cfg.into(),
            out: dir.join("run"),
            data: None,
            train: Some(ev.into()),
            validation: Some(ev.into()),
            split_seed: 1,
            episodes: Some(episodes),
            steps: None,
            seed: None,
            resume,
        }
    }

    fn train(opts: &TrainOptions) -> Result<TrainingSummary> {
        Trainer::new(opts)?.run(&mut ())
    }

    /// Records what the trainer hands to [`TrainingOutputs`].
    #[derive(Default)]
    struct Recorded {
        actors: Vec<String>,
        curves: Vec<usize>,
    }

    impl TrainingOutputs for Recorded {
        fn actor_written(&mut self, out: &OutDir, stem: &str, _: &Policy) -> Result<()> {
            assert!(out.join(&format!("{stem}.json")).exists());
            self.actors.push(stem.into());
            Ok(())
        }
        fn curve_written(&mut self, out: &OutDir, curve: &[CurveRow]) -> Result<()> {
            assert!(out.join("curve.csv").exists());
            self.curves.push(curve.len());
            Ok(())
        }
    }

    #[test]
    fn trainer_writes_outputs_and_resume_matches_a_straight_run() {
        let dir = tempfile::tempdir().unwrap();
        let ev = sine_events(dir.path());
        let cfg = dir.path().join("c.toml");
        std::fs::write(
            &cfg,
            "learning_starts = 150\nbatch_size = 8\nbuffer_size = 10000\nactor_hidden = [8]\ncritic_hidden = [8]\neval_every_episodes = 2\ncheckpoint_every_episodes = 2\n[ou_training]\nevents = 0\n",
        )
        .unwrap();
        let mut recorded = Recorded::default();
        let summary = Trainer::new(&options(dir.path(), &cfg, &ev, 4, false))
            .unwrap()
            .run(&mut recorded)
            .unwrap();
        // A checkpoint at 2 and 4, then the final curve; actor_best at a new best only.
        assert_eq!(recorded.curves, [2, 4, 4]);
        assert_eq!(recorded.actors.last().map(String::as_str), Some("actor"));
        let run_dir = dir.path().join("run");
        for f in [
            "curve.csv",
            "eval.csv",
            "checkpoint.json",
            "replay.bin",
            "actor.json",
            "training.json",
        ] {
            assert!(run_dir.join(f).exists(), "{f}");
        }
        assert_eq!(summary.episodes, 4);
        // The IDM baseline ran on the validation episodes (one event × 3 T).
        let tj: serde_json::Value =
            serde_json::from_slice(&std::fs::read(run_dir.join("training.json")).unwrap()).unwrap();
        let idm = &tj["idm_validation"];
        assert_eq!((&idm["episodes"], &idm["events"]), (&3.into(), &1.into()));
        assert_eq!(
            (&idm["collisions"], &idm["policy"]["kind"]),
            (&0.into(), &"idm".into())
        );
        assert!(idm["mean_reward"].as_f64().is_some() && idm.get("time_gap_s").is_none());
        assert!(tj["validation_s"].as_f64().is_some_and(|s| s >= 0.0));
        let straight: ActorJson =
            serde_json::from_slice(&std::fs::read(run_dir.join("actor.json")).unwrap()).unwrap();
        assert_eq!(
            read_rows::<CurveRow>(&run_dir.join("curve.csv"))
                .unwrap()
                .len(),
            4
        );
        assert_eq!(
            read_rows::<EvalRow>(&run_dir.join("eval.csv"))
                .unwrap()
                .len(),
            2
        );

        // Two episodes, then resume to four: same weights as the straight run.
        let dir2 = tempfile::tempdir().unwrap();
        train(&options(dir2.path(), &cfg, &ev, 2, false)).unwrap();
        let resumed = train(&options(dir2.path(), &cfg, &ev, 4, true)).unwrap();
        assert_eq!(resumed.resumed_from_episode, Some(2));
        let actor: ActorJson =
            serde_json::from_slice(&std::fs::read(dir2.path().join("run/actor.json")).unwrap())
                .unwrap();
        assert_eq!(actor.policy, straight.policy);
        let curve: Vec<CurveRow> = read_rows(&dir2.path().join("run/curve.csv")).unwrap();
        assert_eq!(
            curve,
            read_rows::<CurveRow>(&run_dir.join("curve.csv")).unwrap()
        );
    }

    #[test]
    fn bad_config_names_file_and_line_and_resume_needs_a_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let ev = sine_events(dir.path());
        let cfg = dir.path().join("bad.toml");
        std::fs::write(&cfg, "seed = 1\n\nbatch_size = -3\n").unwrap();
        let e = format!(
            "{:#}",
            train(&options(dir.path(), &cfg, &ev, 1, false)).unwrap_err()
        );
        assert!(e.contains("bad.toml") && e.contains("line 3"), "{e}");
        // Resume without a checkpoint is an error, not a fresh start.
        std::fs::write(&cfg, "seed = 1\n").unwrap();
        let e = format!(
            "{:#}",
            train(&options(dir.path(), &cfg, &ev, 1, true)).unwrap_err()
        );
        assert!(e.contains("checkpoint.json"), "{e}");
    }
}
