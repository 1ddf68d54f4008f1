//! Every TD3 hyperparameter in one struct ([`Td3Config`]), read from TOML
//! with errors that name the file, field and line.

use std::path::Path;

use anyhow::{ensure, Context, Result};
use headway_sim::leaders::noise::LeaderNoiseConfig;
use headway_sim::leaders::ou::OuTrainingConfig;
use headway_sim::leaders::steady::SteadyTrainingConfig;
use serde::{Deserialize, Serialize};

use super::{config_file, OBS_DIM};
use crate::adam::AdamConfig;
use crate::caps::SmoothnessConfig;
use crate::env::EnvConfig;
use crate::reference::ReferenceConfig;

/// Every TD3 hyperparameter (`docs/science.md` §2b). `Default` is that
/// section's set; `configs/td3.toml` writes it out with comments.
///
/// ```
/// let c = headway_rl::td3::Td3Config::default();
/// assert_eq!((c.batch_size, c.learning_starts, c.buffer_size), (256, 25_000, 1_000_000));
/// assert_eq!((c.actor_hidden.clone(), c.critic_hidden.clone()), (vec![64, 64], vec![64, 64]));
/// assert_eq!((c.policy_noise_mps2, c.noise_clip_mps2, c.exploration_noise_mps2), (0.6, 1.5, 0.3));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Td3Config {
    /// Seed of every random draw (initial weights, noise, replay sampling, events, T).
    pub seed: u64,
    /// Training episodes (2000, the paper's recipe).
    pub episodes: u64,
    /// Stop after this many environment steps as well (0: no step limit).
    pub max_steps: u64,
    /// Random warm-up: uniform actions, no updates, for this many steps (25,000).
    pub learning_starts: u64,
    /// Replay buffer capacity, transitions (1e6).
    pub buffer_size: usize,
    /// Minibatch size (256).
    pub batch_size: usize,
    /// Discount γ (0.99).
    pub gamma: f32,
    /// Soft target update rate τ (0.005).
    pub tau: f32,
    /// Actor and target updates every this many critic updates (2).
    pub policy_delay: u64,
    /// Target policy smoothing noise σ, m/s² (0.6 = 0.2 × the half-range 3).
    pub policy_noise_mps2: f32,
    /// Clip of the smoothing noise, m/s² (1.5 = 0.5 × 3).
    pub noise_clip_mps2: f32,
    /// Exploration noise σ, m/s² (0.3).
    pub exploration_noise_mps2: f32,
    /// Critic updates per environment step after the warm-up (1).
    pub updates_per_step: u64,
    /// Run Q2 and the CAPS terms on a second thread (true; see
    /// [`crate::worker`]) inside [`Td3::run_episode`](super::Td3::run_episode) and
    /// [`Td3::with_parallel_critics`](super::Td3::with_parallel_critics), with a large actor (from
    /// [`ROW_SPLIT_MIN_MACS`](super::ROW_SPLIT_MIN_MACS)) half the rows of `π'(s')`, and with
    /// `actor_half_batches` the second half batch of the actor's Q term; a bare
    /// [`Td3::update`](super::Td3::update) outside them runs on one thread. Neither thread
    /// reads what the other writes, so the weights are bit-identical to
    /// the single-thread run (tested).
    pub parallel_critics: bool,
    /// Sum the actor's gradient over two half batches, the second on the
    /// update's second thread under `parallel_critics` (false). It pays
    /// with large actors (a 256-256 actor: `docs/benchmarks.md`, "TD3
    /// update"); at 64-64 the actor's share is too small to matter. The
    /// halves round differently from one pass over the batch, so this is
    /// part of a run's config, not of the thread count: on or off, one
    /// thread and two give the same bits.
    pub actor_half_batches: bool,
    /// Hidden layer widths of the actor ([64, 64]: what the ECU runs).
    pub actor_hidden: Vec<usize>,
    /// Hidden layer widths of each critic: [64, 64] [choice, by measurement].
    /// The TD3 paper's [256, 256] makes one update several times dearer
    /// here (`docs/benchmarks.md`, "TD3 update") for no better policy: over
    /// 300k steps both reach zero validation collisions and the same
    /// validation reward (`docs/decisions/0002-training-recipe.md`).
    pub critic_hidden: Vec<usize>,
    /// Adam of the actor (lr 3e-4).
    pub actor_adam: AdamConfig,
    /// Adam of the critics (lr 3e-4).
    pub critic_adam: AdamConfig,
    /// Observation offset: the network sees `(s - offset) / scale` ([0, 0, 0, 0]).
    pub obs_offset: [f32; OBS_DIM],
    /// Observation scale for `(v, Δv, S, T)` ([25, 10, 100, 2], `docs/science.md` §2b).
    pub obs_scale: [f32; OBS_DIM],
    /// Evaluate on the validation events every this many episodes (0: never).
    pub eval_every_episodes: u64,
    /// Write a checkpoint every this many episodes (0: only at the end).
    pub checkpoint_every_episodes: u64,
    /// The environment and reward (`docs/science.md` §1-§2).
    pub env: EnvConfig,
    /// Synthetic OU-leader episodes mixed into the training events
    /// \[choice] (see [`OuTrainingConfig`]; `events = 0` trains on NGSIM only).
    pub ou_training: OuTrainingConfig,
    /// Steady-phase episodes mixed into the training events \[choice] (see
    /// [`SteadyTrainingConfig`]; `events = 0`: none).
    pub steady_training: SteadyTrainingConfig,
    /// Leader speed noise on every training episode and on the validation
    /// events \[choice] ([`LeaderNoiseConfig`]; `accel_std_mps2 = 0`: none).
    pub leader_noise: LeaderNoiseConfig,
    /// Action smoothness regularisation of the actor \[choice] ([`SmoothnessConfig`]).
    pub smoothness: SmoothnessConfig,
    /// The behaviour prior of the actor loss \[choice] ([`ReferenceConfig`];
    /// `weight = 0`: off).
    pub reference: ReferenceConfig,
    /// A platoon run at every validation \[choice] ([`PlatoonValidationConfig`]).
    pub platoon_validation: PlatoonValidationConfig,
    /// How `headway train` picks `actor_best` \[choice] ([`SelectionConfig`];
    /// `Default`: the reward-only rule).
    pub selection: SelectionConfig,
}

/// The rule that picks `actor_best` among the collision-free validation
/// evaluations (`crate::trainer::best_evaluation`) \[choice]. `Default`
/// (both off) is the reward-only rule: the highest validation mean reward.
///
/// With `characterize`, every validation also characterises the actor on
/// a small grid of synthetic leaders of its own
/// (`crate::trainer::selection_grid`: other speeds, starts and approach
/// cases than `headway characterize` reports, and no test event) and the
/// rule prefers the fewest failing rows of `docs/science.md` §9.7; among
/// those the lowest validation mean |jerk| (`prefer_low_jerk`) or the
/// highest validation reward. The reward-only rule ignores what a driver
/// sees: it kept an actor with 2.5 times IDM's jerk, and actors that fall
/// back hundreds of metres at speed score close to IDM's validation reward.
///
/// With `full_platoons` the selection's platoons are as long as the
/// report's and see three frequencies (`crate::trainer::selection_grid`):
/// the preference for low jerk favours the least damped actor, and a
/// platoon of 10 at one frequency passed actors whose overshoot of 0.3 %
/// per vehicle shows along the report's 20.
///
/// ```
/// let c = headway_rl::td3::SelectionConfig::default();
/// assert!(!c.characterize && !c.prefer_low_jerk && !c.full_platoons);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SelectionConfig {
    /// Characterise the actor at every validation and prefer the fewest failing rows.
    pub characterize: bool,
    /// Among equals, the lowest validation mean |jerk| (else the highest reward).
    pub prefer_low_jerk: bool,
    /// The characterisation's platoons: 20 followers at 12.5 and 17.5 m/s
    /// and the frequencies 0.1, 0.2 and 0.5 rad/s (false: 10 followers at
    /// 15 m/s, 0.2 rad/s).
    pub full_platoons: bool,
}

/// A platoon of the policy behind an OU leader (`docs/science.md` §4-§5), run at every
/// validation for each T of `env.time_gaps_s` \[choice]. A single follower
/// on the validation events does not show string instability: actors with
/// no validation collision still let disturbances grow along a platoon
/// until vehicles collide. `headway train` keeps as `actor_best` only an
/// actor with no collision here either. The seed differs from the seeds
/// `reproduce` uses (1-5) and from the OU training episodes (1000 on).
///
/// ```
/// let c = headway_rl::td3::PlatoonValidationConfig::default();
/// assert_eq!((c.followers, c.duration_s, c.seed), (30, 900.0, 101));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlatoonValidationConfig {
    /// Followers of the platoon (0: no platoon validation).
    pub followers: usize,
    /// Length of the OU leader, s.
    pub duration_s: f64,
    /// Seed of the OU leader and of the initial gaps.
    pub seed: u64,
}

impl Default for PlatoonValidationConfig {
    fn default() -> Self {
        Self {
            followers: 30,
            duration_s: 900.0,
            seed: 101,
        }
    }
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            seed: 1,
            episodes: 2000,
            max_steps: 0,
            learning_starts: 25_000,
            buffer_size: 1_000_000,
            batch_size: 256,
            gamma: 0.99,
            tau: 0.005,
            policy_delay: 2,
            policy_noise_mps2: 0.6,
            noise_clip_mps2: 1.5,
            exploration_noise_mps2: 0.3,
            updates_per_step: 1,
            parallel_critics: true,
            actor_half_batches: false,
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            actor_adam: AdamConfig::default(),
            critic_adam: AdamConfig::default(),
            obs_offset: [0.0; OBS_DIM],
            obs_scale: [25.0, 10.0, 100.0, 2.0],
            eval_every_episodes: 50,
            checkpoint_every_episodes: 100,
            env: EnvConfig::default(),
            ou_training: OuTrainingConfig::default(),
            steady_training: SteadyTrainingConfig::default(),
            leader_noise: LeaderNoiseConfig::default(),
            smoothness: SmoothnessConfig::default(),
            reference: ReferenceConfig::default(),
            platoon_validation: PlatoonValidationConfig::default(),
            selection: SelectionConfig::default(),
        }
    }
}

impl Td3Config {
    /// Parse a TOML config; errors name the field and the line.
    ///
    /// ```
    /// let c = headway_rl::td3::Td3Config::from_toml_str("batch_size = 64\n", "x.toml").unwrap();
    /// assert_eq!(c.batch_size, 64);
    /// let e = headway_rl::td3::Td3Config::from_toml_str("gamma = 2.0\n", "x.toml").unwrap_err();
    /// assert!(format!("{e:#}").contains("gamma"));
    /// let e = headway_rl::td3::Td3Config::from_toml_str("batch = 64\n", "x.toml").unwrap_err();
    /// assert!(format!("{e:#}").contains("line 1"));
    /// ```
    pub fn from_toml_str(text: &str, name: &str) -> Result<Self> {
        let cfg: Self =
            toml::from_str(text).map_err(|e| config_file::toml_error(&e, text, name))?;
        cfg.validate()
            .with_context(|| format!("{name}: invalid config"))?;
        Ok(cfg)
    }

    /// Read and check a TOML config file, with the configs it extends
    /// (`extends = "BASE.toml"`, [`config_file`](super::config_file)).
    ///
    /// ```
    /// let dir = tempfile::tempdir().unwrap();
    /// std::fs::write(dir.path().join("base.toml"), "batch_size = 64\n").unwrap();
    /// let trial = dir.path().join("trial.toml");
    /// std::fs::write(&trial, "extends = \"base.toml\"\ngamma = 0.95\n").unwrap();
    /// let c = headway_rl::td3::Td3Config::load(&trial).unwrap();
    /// assert_eq!((c.batch_size, c.gamma), (64, 0.95));
    /// ```
    pub fn load(path: &Path) -> Result<Self> {
        Ok(config_file::load(path)?.0)
    }

    /// [`Self::load`], with the whole config as TOML: the file's own text,
    /// or, when it extends another, every value of the merged config (a
    /// file that stands alone, to copy into a run).
    ///
    /// ```
    /// let dir = tempfile::tempdir().unwrap();
    /// std::fs::write(dir.path().join("base.toml"), "batch_size = 64\n").unwrap();
    /// let trial = dir.path().join("trial.toml");
    /// std::fs::write(&trial, "extends = \"base.toml\"\ngamma = 0.95\n").unwrap();
    /// let (cfg, text) = headway_rl::td3::Td3Config::load_standalone(&trial).unwrap();
    /// let c = headway_rl::td3::Td3Config::from_toml_str(&text, "copy").unwrap();
    /// assert_eq!(c, cfg);
    /// ```
    pub fn load_standalone(path: &Path) -> Result<(Self, String)> {
        let (cfg, own) = config_file::load(path)?;
        let text = match own {
            Some(text) => text,
            None => format!(
                "# The config of {} with the configs it extends, every value written out.\n{}",
                path.display(),
                toml::to_string(&cfg)
                    .with_context(|| format!("writing out the config of {}", path.display()))?
            ),
        };
        Ok((cfg, text))
    }

    /// Check every value; the error names the field.
    pub fn validate(&self) -> Result<()> {
        ensure!(self.batch_size > 0, "batch_size must be positive");
        ensure!(
            self.buffer_size >= self.batch_size,
            "buffer_size must be at least batch_size"
        );
        ensure!(
            (0.0..=1.0).contains(&self.gamma),
            "gamma must be in [0, 1], got {}",
            self.gamma
        );
        ensure!(
            self.tau > 0.0 && self.tau <= 1.0,
            "tau must be in (0, 1], got {}",
            self.tau
        );
        ensure!(self.policy_delay > 0, "policy_delay must be positive");
        ensure!(
            !self.actor_half_batches || self.batch_size >= 2,
            "actor_half_batches needs a batch_size of at least 2"
        );
        for (n, v) in [
            ("policy_noise_mps2", self.policy_noise_mps2),
            ("noise_clip_mps2", self.noise_clip_mps2),
            ("exploration_noise_mps2", self.exploration_noise_mps2),
        ] {
            ensure!(
                v.is_finite() && v >= 0.0,
                "{n} must be a non-negative number, got {v}"
            );
        }
        ensure!(
            !self.actor_hidden.is_empty() && self.actor_hidden.iter().all(|&h| h > 0),
            "actor_hidden must list positive widths"
        );
        ensure!(
            !self.critic_hidden.is_empty() && self.critic_hidden.iter().all(|&h| h > 0),
            "critic_hidden must list positive widths"
        );
        for (n, a) in [
            ("actor_adam", &self.actor_adam),
            ("critic_adam", &self.critic_adam),
        ] {
            ensure!(a.lr > 0.0 && a.lr.is_finite(), "{n}.lr must be positive");
            ensure!(
                (0.0..1.0).contains(&a.beta1) && (0.0..1.0).contains(&a.beta2),
                "{n}.beta1/beta2 must be in [0, 1)"
            );
            ensure!(a.eps > 0.0, "{n}.eps must be positive");
        }
        ensure!(
            self.obs_scale.iter().all(|s| s.is_finite() && *s > 0.0),
            "obs_scale must be positive"
        );
        ensure!(
            self.obs_offset.iter().all(|s| s.is_finite()),
            "obs_offset must be finite"
        );
        self.env.validate()?;
        self.steady_training.validate()?;
        self.leader_noise.validate(self.env.reward.dt_s)?;
        let m = &self.smoothness;
        for (n, v) in [
            ("smoothness.temporal_weight", m.temporal_weight),
            ("smoothness.spatial_weight", m.spatial_weight),
            ("smoothness.spatial_sigma", m.spatial_sigma),
        ] {
            ensure!(
                v.is_finite() && v >= 0.0,
                "{n} must be a non-negative number, got {v}"
            );
        }
        let r = &self.reference;
        ensure!(
            r.weight.is_finite() && r.weight >= 0.0,
            "reference.weight must be a non-negative number, got {}",
            r.weight
        );
        if r.enabled() {
            r.law.validate().context("reference.law")?;
            ensure!(
                !r.law.has_memory(),
                "reference.law must have no memory (smoothing 1, no leader prefilter: the prior is a function of the state, which holds no previous command), got smoothing {}, leader_filter_s {}, leader_deadband_mps {}",
                r.law.smoothing,
                r.law.leader_filter_s,
                r.law.leader_deadband_mps
            );
            ensure!(
                !self.actor_half_batches,
                "reference.weight > 0 needs actor_half_batches = false (the prior is taken over the whole batch at once)"
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_errors_name_field_and_line() {
        let e = Td3Config::from_toml_str("seed = 1\ntau = \"x\"\n", "c.toml").unwrap_err();
        let m = format!("{e:#}");
        assert!(m.contains("line 2") && m.contains("c.toml"), "{m}");
        let e = Td3Config::from_toml_str("[env]\ntime_gaps_s = []\n", "c.toml").unwrap_err();
        assert!(format!("{e:#}").contains("time_gaps_s"));
        let e = Td3Config::from_toml_str("critic_hidden = [0]\n", "c.toml").unwrap_err();
        assert!(format!("{e:#}").contains("critic_hidden"));
        let e = Td3Config::from_toml_str("actor_half_batches = true\nbatch_size = 1\n", "c.toml")
            .unwrap_err();
        assert!(format!("{e:#}").contains("actor_half_batches"));
    }

    /// The prior is a function of the state: a law with a memory is refused.
    #[test]
    fn a_prior_law_with_memory_is_refused() {
        let prior = "actor_half_batches = false\n[reference]\nweight = 2.0\n[reference.law]\n";
        for memory in [
            "smoothing = 0.5",
            "leader_filter_s = 1.0\nleader_deadband_mps = 0.3",
        ] {
            let e = Td3Config::from_toml_str(&format!("{prior}{memory}\n"), "c.toml").unwrap_err();
            assert!(format!("{e:#}").contains("no memory"), "{memory}: {e:#}");
        }
        let closing = format!("{prior}closing_rel_speed_gain = 1.2\n");
        assert!(Td3Config::from_toml_str(&closing, "c.toml").is_ok());
    }

    /// Every config of `configs/` (trials included) loads with the files it
    /// extends, and the text a run copies parses to the same config.
    #[test]
    fn every_config_loads_and_stands_alone() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut files: Vec<_> = ["", "trials"]
            .iter()
            .flat_map(|d| std::fs::read_dir(root.join(d)).unwrap())
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        assert!(files.len() >= 18, "{files:?}");
        let mut extending = 0;
        for f in &files {
            let (cfg, text) = Td3Config::load_standalone(f).unwrap_or_else(|e| panic!("{e:#}"));
            extending += usize::from(text.starts_with("# The config of"));
            let copy = Td3Config::from_toml_str(&text, "copy")
                .unwrap_or_else(|e| panic!("{}: {e:#}", f.display()));
            assert_eq!(copy, cfg, "{}", f.display());
        }
        assert!(extending >= 16, "the trials extend a recipe ({extending})");
    }

    #[test]
    fn shipped_config_is_the_default() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/td3.toml");
        assert_eq!(Td3Config::load(&path).unwrap(), Td3Config::default());
    }
}
