//! The car-following environment of `docs/science.md` §1-§2: the agent follows the
//! leader of one NGSIM event from the event's first gap and follower speed.
//!
//! - state `s = (v, Δv, S, T)` ([`Obs`]), action `a ∈ [a_min, a_max]`;
//! - update (`docs/science.md` §1): `v' = max(0, v + aΔT)`, `Δv' = v_leader' - v'`,
//!   `S' = S + Δv'ΔT` ([`headway_sim::vehicle::follow`]);
//! - reward (`docs/science.md` §2): [`headway_sim::reward::reward`] on the new speed, the
//!   realised acceleration `(v' - v)/ΔT` and the previous one (the event's
//!   initial acceleration, [`EnvConfig::initial_accel_mps2`], for the first step);
//! - episode: an event drawn uniformly at random and `T` drawn uniformly
//!   from [`EnvConfig::time_gaps_s`]; a collision (`S' ≤ 0`) terminates with
//!   the collision reward, the end of the event truncates (TD3 bootstraps).

use std::sync::Arc;

use anyhow::{bail, ensure, Result};
use rand::Rng;
use serde::{Deserialize, Serialize};

use headway_io::events::Event;
use headway_sim::fuel::vtcpfm::fuel_rate;
use headway_sim::leaders::noise::LeaderNoiseConfig;
use headway_sim::reward::{reward, RewardConfig, RewardInputs, RewardTerms};
use headway_sim::vehicle::follow;

/// The environment's constants. `Default` is `docs/science.md` §1-§2.
///
/// ```
/// let c = headway_rl::env::EnvConfig::default();
/// assert_eq!(c.time_gaps_s, vec![1.0, 1.5, 2.0]);
/// assert_eq!((c.reward.accel_min_mps2, c.reward.accel_max_mps2), (-4.0, 2.0));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Desired time gaps T drawn (uniformly) per episode, s ({1.0, 1.5, 2.0}, `docs/science.md` §2 \[choice]).
    pub time_gaps_s: Vec<f64>,
    /// Acceleration before the first step, m/s²: the events format carries
    /// no accelerations, so 0 (`docs/science.md` §2: "0 where the data has none").
    pub initial_accel_mps2: f64,
    /// The reward (`docs/science.md` §2); its `accel_min_mps2`/`accel_max_mps2` are the
    /// action range and its `dt_s` must equal the events' time step.
    pub reward: RewardConfig,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            time_gaps_s: vec![1.0, 1.5, 2.0],
            initial_accel_mps2: 0.0,
            reward: RewardConfig::default(),
        }
    }
}

impl EnvConfig {
    /// Check the values (names the field at fault).
    pub fn validate(&self) -> Result<()> {
        ensure!(
            !self.time_gaps_s.is_empty(),
            "env.time_gaps_s must not be empty"
        );
        for t in &self.time_gaps_s {
            ensure!(
                t.is_finite() && *t > 0.0,
                "env.time_gaps_s: {t} is not a positive time gap"
            );
        }
        ensure!(
            self.initial_accel_mps2.is_finite(),
            "env.initial_accel_mps2 must be finite"
        );
        let r = &self.reward;
        ensure!(
            r.accel_min_mps2.is_finite()
                && r.accel_max_mps2.is_finite()
                && r.accel_min_mps2 < r.accel_max_mps2,
            "env.reward.accel_min_mps2 must be below accel_max_mps2, got [{}, {}]",
            r.accel_min_mps2,
            r.accel_max_mps2
        );
        ensure!(
            r.dt_s.is_finite() && r.dt_s > 0.0,
            "env.reward.dt_s must be positive, got {}",
            r.dt_s
        );
        ensure!(
            (0.0..=1.0).contains(&r.eff_core_weight),
            "env.reward.eff_core_weight must be in [0, 1], got {}",
            r.eff_core_weight
        );
        for (n, v) in [
            ("eff_core_sigma", r.eff_core_sigma),
            ("cth_rate_per_s", r.cth_rate_per_s),
            ("cth_max_rate_mps", r.cth_max_rate_mps),
            ("cth_scale_mps", r.cth_scale_mps),
            ("gap_log_cap", r.gap_log_cap),
        ] {
            ensure!(
                v.is_finite() && v > 0.0,
                "env.reward.{n} must be positive, got {v}"
            );
        }
        for (n, v) in [("w_cth", r.w_cth), ("w_gap", r.w_gap)] {
            ensure!(
                v.is_finite() && v >= 0.0,
                "env.reward.{n} must be a number >= 0, got {v}"
            );
        }
        r.fuel.validate()?;
        Ok(())
    }
}

/// The agent's state `s = (v, Δv, S, T)` (`docs/science.md` §1), in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Obs {
    /// Ego speed v, m/s.
    pub speed_mps: f64,
    /// Relative speed Δv = v_leader - v, m/s.
    pub rel_speed_mps: f64,
    /// Gap S, m.
    pub gap_m: f64,
    /// Desired time gap T, s.
    pub time_gap_s: f64,
}

impl Obs {
    /// As the array `[v, Δv, S, T]`.
    pub fn to_array(&self) -> [f64; 4] {
        [
            self.speed_mps,
            self.rel_speed_mps,
            self.gap_m,
            self.time_gap_s,
        ]
    }
}

/// What one step returns.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// The next state.
    pub obs: Obs,
    /// Every reward term and the total (`docs/science.md` §2).
    pub reward: RewardTerms,
    /// The realised acceleration, m/s² (after clipping to the action range and `v ≥ 0`).
    pub accel_mps2: f64,
    /// Jerk `(a_t - a_{t-1})/ΔT`, m/s³.
    pub jerk_mps3: f64,
    /// Fuel of the step, L (VT-CPFM-1 at the new speed and realised acceleration).
    pub fuel_l: f64,
    /// Distance of the step, m (`v' ΔT`).
    pub distance_m: f64,
    /// Collision: the episode ends and TD3 does not bootstrap.
    pub terminated: bool,
    /// End of the event: the episode ends, TD3 bootstraps.
    pub truncated: bool,
}

/// The environment over a set of events.
///
/// ```
/// use headway_io::events::Event;
/// use headway_rl::env::{CarFollowingEnv, EnvConfig};
/// use rand::SeedableRng;
/// let e = Event { id: "c".into(), dt: 0.1, gap_m: vec![20.0; 5], follower_speed_mps: vec![10.0; 5],
///     relative_speed_mps: vec![0.0; 5], leader_speed_mps: vec![10.0; 5] };
/// let mut env = CarFollowingEnv::new(vec![e], EnvConfig::default()).unwrap();
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// let o = env.reset(&mut rng);
/// assert_eq!((o.speed_mps, o.gap_m), (10.0, 20.0));
/// let mut steps = 0;
/// loop { steps += 1; if env.step(0.0).truncated { break; } }
/// assert_eq!(steps, 4);
/// ```
#[derive(Debug, Clone)]
pub struct CarFollowingEnv {
    /// Shared: a vector of environments holds one copy of the events.
    events: Arc<Vec<Event>>,
    cfg: EnvConfig,
    event: usize,
    i: usize,
    v: f64,
    s: f64,
    t_gap: f64,
    prev_a: f64,
    /// The leader speeds of the current episode: the event's, or a noisy
    /// copy ([`Self::perturb_leader`]).
    leader: Vec<f64>,
}

impl CarFollowingEnv {
    /// An environment over `events` (each at least 2 samples, time step = `cfg.reward.dt_s`).
    pub fn new(events: Vec<Event>, cfg: EnvConfig) -> Result<Self> {
        Self::shared(Arc::new(events), cfg)
    }

    /// An environment over events shared with other environments (one
    /// copy of the events for a whole vector of environments).
    ///
    /// ```
    /// use headway_io::events::Event;
    /// use headway_rl::env::{CarFollowingEnv, EnvConfig};
    /// let e = Event { id: "c".into(), dt: 0.1, gap_m: vec![20.0; 5], follower_speed_mps: vec![10.0; 5],
    ///     relative_speed_mps: vec![0.0; 5], leader_speed_mps: vec![10.0; 5] };
    /// let events = std::sync::Arc::new(vec![e]);
    /// let a = CarFollowingEnv::shared(events.clone(), EnvConfig::default()).unwrap();
    /// let b = CarFollowingEnv::shared(events, EnvConfig::default()).unwrap();
    /// assert!(std::ptr::eq(a.events(), b.events()));
    /// ```
    pub fn shared(events: Arc<Vec<Event>>, cfg: EnvConfig) -> Result<Self> {
        cfg.validate()?;
        if events.is_empty() {
            bail!("the environment needs at least one event");
        }
        for e in events.iter() {
            ensure!(
                e.len() >= 2,
                "event {} has {} samples; an episode needs 2",
                e.id,
                e.len()
            );
            ensure!(
                (e.dt - cfg.reward.dt_s).abs() < 1e-9,
                "event {} has time step {} s, the reward's dt_s is {} s",
                e.id,
                e.dt,
                cfg.reward.dt_s
            );
            ensure!(
                e.follower_speed_mps.len() == e.len() && e.leader_speed_mps.len() == e.len(),
                "event {} has columns of different lengths",
                e.id
            );
        }
        Ok(Self {
            cfg,
            event: 0,
            i: 0,
            v: 0.0,
            s: 0.0,
            t_gap: 1.0,
            prev_a: 0.0,
            leader: events[0].leader_speed_mps.clone(),
            events,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// The events.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Index of the current episode's event.
    pub fn event_index(&self) -> usize {
        self.event
    }

    /// Start an episode on a random event with a random T (`docs/science.md` §2).
    pub fn reset(&mut self, rng: &mut impl Rng) -> Obs {
        let e = rng.random_range(0..self.events.len());
        let t = self.cfg.time_gaps_s[rng.random_range(0..self.cfg.time_gaps_s.len())];
        self.reset_to(e, t)
    }

    /// Start a training episode as `headway train` does: [`Self::reset`],
    /// then, when `noise` is on, [`Self::perturb_leader`] (both draws from
    /// `rng`, in that order).
    ///
    /// ```
    /// use headway_sim::leaders::{noise::LeaderNoiseConfig, Event};
    /// use headway_rl::env::{CarFollowingEnv, EnvConfig};
    /// use rand::SeedableRng;
    /// let e = Event { id: "c".into(), dt: 0.1, gap_m: vec![20.0; 50], follower_speed_mps: vec![10.0; 50],
    ///     relative_speed_mps: vec![0.0; 50], leader_speed_mps: vec![10.0; 50] };
    /// let mut env = CarFollowingEnv::new(vec![e], EnvConfig::default()).unwrap();
    /// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    /// let o = env.reset_episode(&LeaderNoiseConfig::off(), &mut rng);
    /// assert_eq!(o.gap_m, 20.0);
    /// ```
    pub fn reset_episode(&mut self, noise: &LeaderNoiseConfig, rng: &mut impl Rng) -> Obs {
        let obs = self.reset(rng);
        if noise.enabled() {
            self.perturb_leader(noise, rng)
        } else {
            obs
        }
    }

    /// Start an episode on event `event` with time gap `time_gap_s`
    /// (evaluation); `event` is taken modulo the number of events.
    pub fn reset_to(&mut self, event: usize, time_gap_s: f64) -> Obs {
        self.event = event % self.events.len();
        let e = &self.events[self.event];
        self.i = 0;
        self.v = e.follower_speed_mps[0];
        self.s = e.gap_m[0];
        self.t_gap = time_gap_s;
        self.prev_a = self.cfg.initial_accel_mps2;
        self.leader.clear();
        self.leader.extend_from_slice(&e.leader_speed_mps);
        self.obs()
    }

    /// Replace the current episode's leader speeds by a noisy copy of the
    /// event's (training augmentation, [`LeaderNoiseConfig`]); call right
    /// after a reset. The first sample, and so the returned state, is
    /// unchanged.
    ///
    /// ```
    /// use headway_sim::leaders::{noise::LeaderNoiseConfig, Event};
    /// use headway_rl::env::{CarFollowingEnv, EnvConfig};
    /// use rand::SeedableRng;
    /// let e = Event { id: "c".into(), dt: 0.1, gap_m: vec![20.0; 50], follower_speed_mps: vec![10.0; 50],
    ///     relative_speed_mps: vec![0.0; 50], leader_speed_mps: vec![10.0; 50] };
    /// let mut env = CarFollowingEnv::new(vec![e], EnvConfig::default()).unwrap();
    /// let o = env.reset_to(0, 1.5);
    /// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    /// assert_eq!(env.perturb_leader(&LeaderNoiseConfig::default(), &mut rng), o);
    /// for _ in 0..20 { env.step(0.0); }
    /// assert_ne!(env.obs().rel_speed_mps, 0.0);
    /// ```
    pub fn perturb_leader(&mut self, noise: &LeaderNoiseConfig, rng: &mut impl Rng) -> Obs {
        let e = &self.events[self.event];
        self.leader = noise.perturb(&e.leader_speed_mps, self.cfg.reward.dt_s, rng);
        self.obs()
    }

    /// The current state.
    pub fn obs(&self) -> Obs {
        Obs {
            speed_mps: self.v,
            rel_speed_mps: self.leader[self.i] - self.v,
            gap_m: self.s,
            time_gap_s: self.t_gap,
        }
    }

    /// Apply acceleration `accel_mps2` (clipped to the action range) for
    /// one step. After `terminated` or `truncated`, call [`Self::reset`].
    pub fn step(&mut self, accel_mps2: f64) -> Step {
        let r = &self.cfg.reward;
        let a = accel_mps2.clamp(r.accel_min_mps2, r.accel_max_mps2);
        let e = &self.events[self.event];
        let dt = r.dt_s;
        let vl1 = self.leader[self.i + 1];
        let next = follow(self.v, self.s, a, vl1, dt);
        let (v1, s1, a_real) = (next.speed_mps, next.gap_m, next.accel_mps2);
        let terms = reward(
            r,
            &RewardInputs {
                gap_m: s1,
                speed_mps: v1,
                leader_speed_mps: vl1,
                time_gap_s: self.t_gap,
                accel_mps2: a_real,
                prev_accel_mps2: self.prev_a,
            },
        );
        let jerk = (a_real - self.prev_a) / dt;
        self.v = v1;
        self.s = s1;
        self.prev_a = a_real;
        self.i += 1;
        let terminated = terms.collision;
        let truncated = !terminated && self.i + 1 >= e.len();
        Step {
            obs: self.obs(),
            reward: terms,
            accel_mps2: a_real,
            jerk_mps3: jerk,
            fuel_l: fuel_rate(&r.fuel, v1, a_real) * dt,
            distance_m: v1 * dt,
            terminated,
            truncated,
        }
    }
}

/// Per-term sums of one episode (`docs/science.md` §2: each term logged separately).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    /// Steps taken.
    pub length: usize,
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
    /// Σ f_Cth (0 unless `env.reward.w_cth` is set).
    pub f_cth: f64,
    /// Σ f_Gap (0 unless `env.reward.w_gap` is set).
    pub f_gap: f64,
    /// The episode ended in a collision.
    pub collided: bool,
    /// Smallest finite TTC seen, s (`+∞` if never closing in).
    pub min_ttc_s: f64,
    /// Smallest gap, m.
    pub min_gap_m: f64,
    /// Σ |jerk|, m/s³ (divide by `length` for the mean).
    pub sum_abs_jerk: f64,
    /// Σ fuel, L.
    pub fuel_l: f64,
    /// Σ distance, m.
    pub distance_m: f64,
}

impl EpisodeStats {
    /// Empty statistics.
    pub fn new() -> Self {
        Self {
            min_ttc_s: f64::INFINITY,
            min_gap_m: f64::INFINITY,
            ..Self::default()
        }
    }

    /// Add one step.
    pub fn add(&mut self, s: &Step) {
        self.length += 1;
        self.reward += s.reward.total;
        self.f_ttc += s.reward.f_ttc;
        self.f_eff += s.reward.f_eff;
        self.f_jerk += s.reward.f_jerk;
        self.f_speed += s.reward.f_speed;
        self.f_fuel += s.reward.f_fuel;
        self.f_cth += s.reward.f_cth;
        self.f_gap += s.reward.f_gap;
        self.collided |= s.terminated;
        if !s.terminated {
            self.min_ttc_s = self.min_ttc_s.min(s.reward.ttc_s);
        } else {
            self.min_ttc_s = 0.0;
        }
        self.min_gap_m = self.min_gap_m.min(s.obs.gap_m);
        self.sum_abs_jerk += s.jerk_mps3.abs();
        self.fuel_l += s.fuel_l;
        self.distance_m += s.distance_m;
    }

    /// Mean |jerk|, m/s³.
    pub fn mean_abs_jerk(&self) -> f64 {
        if self.length == 0 {
            0.0
        } else {
            self.sum_abs_jerk / self.length as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn event(leader: Vec<f64>, gap0: f64, v0: f64) -> Event {
        let n = leader.len();
        let mut gap = vec![gap0; n];
        let mut fv = vec![v0; n];
        let mut rel = vec![0.0; n];
        for i in 0..n {
            rel[i] = leader[i] - v0;
            gap[i] = gap0;
            fv[i] = v0;
        }
        Event {
            id: "t".into(),
            dt: 0.1,
            gap_m: gap,
            follower_speed_mps: fv,
            relative_speed_mps: rel,
            leader_speed_mps: leader,
        }
    }

    #[test]
    fn step_by_hand() {
        // v = 10, S = 20, leader 12 then 12.5; a = 1.5, prior acceleration 0.
        let e = event(vec![12.0, 12.5, 12.5], 20.0, 10.0);
        let mut env = CarFollowingEnv::new(vec![e], EnvConfig::default()).unwrap();
        let o = env.reset_to(0, 1.5);
        assert_eq!(o.to_array(), [10.0, 2.0, 20.0, 1.5]);
        let s = env.step(1.5);
        // v' = 10.15, Δv' = 12.5 - 10.15 = 2.35, S' = 20 + 0.235 = 20.235.
        assert!((s.obs.speed_mps - 10.15).abs() < 1e-12);
        assert!((s.obs.rel_speed_mps - 2.35).abs() < 1e-12);
        assert!((s.obs.gap_m - 20.235).abs() < 1e-12);
        assert!((s.accel_mps2 - 1.5).abs() < 1e-12);
        // Jerk from the initial acceleration 0: 15 m/s³, f = -(15/60)^1
        // (the default exponent 1, a [choice]).
        assert!((s.jerk_mps3 - 15.0).abs() < 1e-9);
        assert!((s.reward.f_jerk + 0.25).abs() < 1e-9);
        // Not closing in: TTC term 0. Efficiency at S* = 2 + 10.15·1.5 = 17.225.
        assert_eq!(s.reward.f_ttc, 0.0);
        let l = (20.235f64 / 17.225).ln();
        assert!((s.reward.f_eff - (-(l * l) / 2.0).exp()).abs() < 1e-12);
        assert!((s.distance_m - 1.015).abs() < 1e-12);
        let rate = fuel_rate(&RewardConfig::default().fuel, 10.15, 1.5);
        assert!((s.fuel_l - rate * 0.1).abs() < 1e-15);
        assert!(!s.terminated && !s.truncated);
        // Second step: a = -4 clipped from -9; jerk (-4 - 1.5)/0.1 = -55.
        let s2 = env.step(-9.0);
        assert!((s2.accel_mps2 + 4.0).abs() < 1e-9);
        assert!((s2.jerk_mps3 + 55.0).abs() < 1e-9);
        assert!(s2.truncated && !s2.terminated);
    }

    #[test]
    fn collision_terminates_with_penalty() {
        // 1 m gap, leader stopped, ego at 20 m/s: S' = 1 + 0.1·(0 - 19.6) < 0.
        let e = event(vec![0.0; 10], 1.0, 20.0);
        let mut env = CarFollowingEnv::new(vec![e], EnvConfig::default()).unwrap();
        env.reset_to(0, 1.0);
        let s = env.step(-4.0);
        assert!(s.terminated && !s.truncated);
        assert_eq!(s.reward.total, -50.0);
        let mut st = EpisodeStats::new();
        st.add(&s);
        assert!(st.collided && st.min_ttc_s == 0.0);
    }

    #[test]
    fn reset_draws_events_and_time_gaps() {
        let evs: Vec<Event> = (0..4)
            .map(|k| event(vec![10.0 + k as f64; 3], 20.0, 10.0))
            .collect();
        let mut env = CarFollowingEnv::new(evs, EnvConfig::default()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut seen_e = [false; 4];
        let mut seen_t = std::collections::BTreeSet::new();
        for _ in 0..100 {
            let o = env.reset(&mut rng);
            seen_e[env.event_index()] = true;
            seen_t.insert((o.time_gap_s * 10.0) as i64);
        }
        assert!(seen_e.iter().all(|&s| s));
        assert_eq!(seen_t.into_iter().collect::<Vec<_>>(), vec![10, 15, 20]);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let e = event(vec![10.0; 3], 20.0, 10.0);
        assert!(CarFollowingEnv::new(vec![], EnvConfig::default()).is_err());
        let short = event(vec![10.0], 20.0, 10.0);
        assert!(CarFollowingEnv::new(vec![short], EnvConfig::default()).is_err());
        let c = EnvConfig {
            time_gaps_s: vec![],
            ..EnvConfig::default()
        };
        assert!(CarFollowingEnv::new(vec![e.clone()], c)
            .unwrap_err()
            .to_string()
            .contains("time_gaps_s"));
        let e2 = Event { dt: 0.5, ..e };
        assert!(CarFollowingEnv::new(vec![e2], EnvConfig::default()).is_err());
    }
}
