//! The lowest mean |jerk| a linear follower without overshoot can have
//! behind given leaders (`docs/science.md` §9.9), in the metric the
//! controller is judged by.
//!
//! [`crate::jerk_floor`] bounds the RMS jerk of followers that are string
//! stable in L2. The seeds table judges mean |jerk|, not RMS, and the peak
//! line of §9.6 asks more than L2 stability. This module bounds
//! the metric itself, over every linear follower whose speed is a causal
//! filter of the leader's, `v[i] = Σ_{k=1..K} h_k v_leader[i−k]`, and that
//!
//! - holds `S0 + vT`: `Σ h_k = 1` and `Σ k ΔT h_k = T` (the mean lag is T,
//!   the `Γ(s) = 1 − Ts + O(s²)` of §9.8);
//! - does not overshoot: its speed step response `Σ_{k≤m} h_k` stays in
//!   `[0, 1]`, so a leader's step never makes the first follower's speed
//!   deviation larger than the leader's (the braking platoon's peak line);
//! - is string stable in L2: `|H(e^{jωΔT})| ≤ 1` on a grid of ω.
//!
//! Behind the leaders, after the first `K + 2` samples of each event, such a
//! follower's jerk is `Σ h_k J[i−k]` with `J` the leader's jerk, so the
//! lowest mean |jerk| is a linear programme with second-order cones (the
//! gain constraints), solved with Clarabel. The taps are fitted to the very
//! leaders they are judged on, so the figure is optimistic for a follower
//! tuned without them: a lower bound for the linear class.
//!
//! ```
//! use headway_sim::jerk_bound::{first_order_taps, mean_abs_jerk_of_taps, LeaderJerkRows};
//! use headway_io::events::Event;
//! let n = 400;
//! let v: Vec<f64> = (0..n).map(|i| 10.0 + 0.3 * (3.0 * i as f64 * 0.1).sin()).collect();
//! let e = Event { id: "1".into(), dt: 0.1, gap_m: vec![20.0; n], follower_speed_mps: v.clone(),
//!     relative_speed_mps: vec![0.0; n], leader_speed_mps: v };
//! let rows = LeaderJerkRows::new(&[e], 20, 1).unwrap();
//! // A slower first-order follower passes less of the leader's jerk.
//! let fast = mean_abs_jerk_of_taps(&rows, &first_order_taps(0.5, 0.1, 20));
//! let slow = mean_abs_jerk_of_taps(&rows, &first_order_taps(1.0, 0.1, 20));
//! assert!(slow < fast);
//! ```

use std::f64::consts::PI;

use anyhow::{ensure, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT, ZeroConeT,
};
use headway_io::events::Event;
use serde::{Deserialize, Serialize};

use crate::jerk_floor::leader_jerk;

/// Settings of the bound. `Default`: the figures of `docs/science.md` §9.9.
///
/// ```
/// let c = headway_sim::jerk_bound::JerkBoundConfig::default();
/// assert_eq!(c.taps(1.0, 0.1), 60);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JerkBoundConfig {
    /// The filter's memory as a multiple of T \[choice]: 6 T holds all but
    /// e^−6 of the first-order follower's response.
    pub memory_per_time_gap: f64,
    /// Samples the programme is fitted on at most: every n-th row is kept so
    /// that no more remain (the bound moves by less than 1 % from 6000 rows
    /// to all 73 000 at T = 1 s).
    pub max_samples: usize,
    /// Frequencies on `(0, π/ΔT]` where `|H| ≤ 1` is imposed.
    pub gain_frequencies: usize,
}

impl Default for JerkBoundConfig {
    fn default() -> Self {
        Self {
            memory_per_time_gap: 6.0,
            max_samples: 8000,
            gain_frequencies: 400,
        }
    }
}

impl JerkBoundConfig {
    /// Taps K of the filter at T: `ceil(memory_per_time_gap · T / ΔT)`.
    ///
    /// ```
    /// let c = headway_sim::jerk_bound::JerkBoundConfig::default();
    /// assert_eq!(c.taps(2.0, 0.1), 120);
    /// ```
    pub fn taps(&self, time_gap_s: f64, dt_s: f64) -> usize {
        (self.memory_per_time_gap * time_gap_s / dt_s - 1e-9).ceil() as usize
    }
}

/// The leaders' jerk as regression rows: row r holds
/// `J[i−1], …, J[i−K]` for one sample i ≥ K + 2 of one event, where
/// `J[m]` is the leader's jerk at sample m ([`leader_jerk`]).
///
/// ```
/// use headway_sim::jerk_bound::LeaderJerkRows;
/// use headway_io::events::Event;
/// let v: Vec<f64> = (0..10).map(|i| (i * i) as f64 * 0.01).collect(); // constant jerk
/// let e = Event { id: "1".into(), dt: 0.1, gap_m: vec![20.0; 10], follower_speed_mps: v.clone(),
///     relative_speed_mps: vec![0.0; 10], leader_speed_mps: v };
/// let rows = LeaderJerkRows::new(&[e], 3, 1).unwrap();
/// assert_eq!(rows.len(), 10 - 3 - 2);
/// assert!(rows.row(0).iter().all(|j| (j - 2.0).abs() < 1e-9));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderJerkRows {
    /// K.
    pub taps: usize,
    /// ΔT, s.
    pub dt_s: f64,
    values: Vec<f64>,
}

impl LeaderJerkRows {
    /// The rows of `events` for a K-tap filter, every `stride`-th kept.
    ///
    /// ```
    /// use headway_sim::jerk_bound::LeaderJerkRows;
    /// assert!(LeaderJerkRows::new(&[], 3, 1).is_err());
    /// ```
    pub fn new(events: &[Event], taps: usize, stride: usize) -> Result<Self> {
        ensure!(taps >= 1, "the filter needs at least one tap");
        ensure!(stride >= 1, "the stride must be at least 1");
        let dt_s = events.first().map_or(0.1, |e| e.dt);
        ensure!(
            events.iter().all(|e| (e.dt - dt_s).abs() < 1e-9),
            "the events must share one time step"
        );
        let mut values = Vec::new();
        let mut seen = 0usize;
        for e in events {
            // jerk[m − 2] is J[m]
            let jerk = leader_jerk(&e.leader_speed_mps, dt_s);
            for i in taps + 2..e.leader_speed_mps.len() {
                if seen.is_multiple_of(stride) {
                    values.extend((1..=taps).map(|k| jerk[i - k - 2]));
                }
                seen += 1;
            }
        }
        ensure!(
            !values.is_empty(),
            "no event is longer than {} samples ({} events)",
            taps + 2,
            events.len()
        );
        Ok(Self { taps, dt_s, values })
    }

    /// Rows the events give a K-tap filter before any is skipped: one per
    /// sample i ≥ K + 2 of each event.
    ///
    /// ```
    /// # use headway_sim::jerk_bound::LeaderJerkRows;
    /// # use headway_io::events::Event;
    /// let v = vec![10.0; 12];
    /// let e = Event { id: "1".into(), dt: 0.1, gap_m: vec![20.0; 12], follower_speed_mps: v.clone(),
    ///     relative_speed_mps: vec![0.0; 12], leader_speed_mps: v };
    /// assert_eq!(LeaderJerkRows::available(&[e], 4), 6);
    /// ```
    pub fn available(events: &[Event], taps: usize) -> usize {
        events
            .iter()
            .map(|e| e.leader_speed_mps.len().saturating_sub(taps + 2))
            .sum()
    }

    /// Rows, one per kept sample.
    ///
    /// ```
    /// # use headway_sim::jerk_bound::LeaderJerkRows;
    /// # use headway_io::events::Event;
    /// let v = vec![10.0; 12];
    /// let e = Event { id: "1".into(), dt: 0.1, gap_m: vec![20.0; 12], follower_speed_mps: v.clone(),
    ///     relative_speed_mps: vec![0.0; 12], leader_speed_mps: v };
    /// assert_eq!(LeaderJerkRows::new(&[e], 4, 2).unwrap().len(), 3); // 6 samples, every 2nd
    /// ```
    pub fn len(&self) -> usize {
        self.values.len() / self.taps
    }

    /// Never: [`LeaderJerkRows::new`] refuses an empty set.
    ///
    /// ```
    /// # use headway_sim::jerk_bound::LeaderJerkRows;
    /// # use headway_io::events::Event;
    /// let v = vec![10.0; 12];
    /// let e = Event { id: "1".into(), dt: 0.1, gap_m: vec![20.0; 12], follower_speed_mps: v.clone(),
    ///     relative_speed_mps: vec![0.0; 12], leader_speed_mps: v };
    /// assert!(!LeaderJerkRows::new(&[e], 4, 1).unwrap().is_empty());
    /// ```
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Row r: `J[i−1], …, J[i−K]`.
    ///
    /// ```
    /// # use headway_sim::jerk_bound::LeaderJerkRows;
    /// # use headway_io::events::Event;
    /// let v = vec![10.0; 12];
    /// let e = Event { id: "1".into(), dt: 0.1, gap_m: vec![20.0; 12], follower_speed_mps: v.clone(),
    ///     relative_speed_mps: vec![0.0; 12], leader_speed_mps: v };
    /// assert_eq!(LeaderJerkRows::new(&[e], 4, 1).unwrap().row(0), &[0.0; 4]);
    /// ```
    pub fn row(&self, r: usize) -> &[f64] {
        &self.values[r * self.taps..(r + 1) * self.taps]
    }
}

/// The taps of the first-order follower `Γ = 1/(1 + Ts)` in discrete time,
/// `h_k ∝ (1 − ΔT/T)^{k−1}` (mean lag T), truncated at K and scaled to sum 1:
/// the reference law with `k_V = 1` as a filter (§2c).
///
/// ```
/// let h = headway_sim::jerk_bound::first_order_taps(1.0, 0.1, 60);
/// assert!((h.iter().sum::<f64>() - 1.0).abs() < 1e-12);
/// assert!(h.windows(2).all(|w| w[1] < w[0]));
/// ```
pub fn first_order_taps(time_gap_s: f64, dt_s: f64, taps: usize) -> Vec<f64> {
    let r = (1.0 - dt_s / time_gap_s).max(0.0);
    let mut h: Vec<f64> = (0..taps).map(|k| r.powi(k as i32)).collect();
    let sum: f64 = h.iter().sum();
    h.iter_mut().for_each(|x| *x /= sum);
    h
}

/// Mean |Σ h_k J[i−k]| over the rows: the steady mean |jerk| of the
/// follower with taps `h` behind these leaders, m/s³.
///
/// ```
/// # use headway_sim::jerk_bound::{mean_abs_jerk_of_taps, LeaderJerkRows};
/// # use headway_io::events::Event;
/// let v = vec![10.0; 12];
/// let e = Event { id: "1".into(), dt: 0.1, gap_m: vec![20.0; 12], follower_speed_mps: v.clone(),
///     relative_speed_mps: vec![0.0; 12], leader_speed_mps: v };
/// let rows = LeaderJerkRows::new(&[e], 2, 1).unwrap();
/// assert_eq!(mean_abs_jerk_of_taps(&rows, &[0.5, 0.5]), 0.0); // a constant leader
/// ```
pub fn mean_abs_jerk_of_taps(rows: &LeaderJerkRows, taps: &[f64]) -> f64 {
    let sum: f64 = (0..rows.len())
        .map(|r| {
            rows.row(r)
                .iter()
                .zip(taps)
                .map(|(j, h)| j * h)
                .sum::<f64>()
                .abs()
        })
        .sum();
    sum / rows.len() as f64
}

/// The largest gain `|H(e^{jωΔT})|` of taps `h` on `points` frequencies of
/// `(0, π/ΔT]`.
///
/// ```
/// let g = headway_sim::jerk_bound::max_gain(&[0.5, 0.5], 0.1, 100);
/// assert!((g - 1.0).abs() < 1e-3); // an average passes the slowest motion whole
/// ```
pub fn max_gain(taps: &[f64], dt_s: f64, points: usize) -> f64 {
    gain_grid(dt_s, points)
        .map(|w| {
            let (re, im) = response(taps, dt_s, w);
            re.hypot(im)
        })
        .fold(0.0, f64::max)
}

fn gain_grid(dt_s: f64, points: usize) -> impl Iterator<Item = f64> {
    let top = PI / dt_s;
    (1..=points).map(move |p| top * p as f64 / points as f64)
}

fn response(taps: &[f64], dt_s: f64, omega: f64) -> (f64, f64) {
    taps.iter()
        .enumerate()
        .fold((0.0, 0.0), |(re, im), (k, h)| {
            let phase = omega * dt_s * (k + 1) as f64;
            (re + h * phase.cos(), im - h * phase.sin())
        })
}

/// The bound at one T.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JerkBound {
    /// T, s.
    pub time_gap_s: f64,
    /// K.
    pub taps: usize,
    /// Rows the programme was fitted on.
    pub samples: usize,
    /// The lowest steady mean |jerk| of a linear follower without overshoot, m/s³.
    pub bound_mean_abs_jerk: f64,
    /// The first-order follower ([`first_order_taps`]) on the same rows, m/s³.
    pub first_order_mean_abs_jerk: f64,
    /// `bound / first order`.
    pub bound_over_first_order: f64,
    /// The same programme without the step-response condition (string
    /// stable in L2 only, overshoot allowed), m/s³: what the peak line costs.
    pub l2_only_mean_abs_jerk: f64,
    /// The largest gain of the optimal taps on the grid (≤ 1 up to the solver's tolerance).
    pub max_gain: f64,
    /// The optimal taps `h_1, …, h_K`.
    pub optimal_taps: Vec<f64>,
}

/// Solve the programme of the module docs at `time_gap_s`.
///
/// ```
/// use headway_sim::jerk_bound::{jerk_bound, JerkBoundConfig};
/// use headway_io::events::Event;
/// let n = 300;
/// // A leader with fast wiggles: the best filter passes less of them than the first-order one.
/// let v: Vec<f64> = (0..n).map(|i| 15.0 + 0.2 * (4.0 * i as f64 * 0.1).sin()).collect();
/// let e = Event { id: "1".into(), dt: 0.1, gap_m: vec![20.0; n], follower_speed_mps: v.clone(),
///     relative_speed_mps: vec![0.0; n], leader_speed_mps: v };
/// let cfg = JerkBoundConfig { max_samples: 500, gain_frequencies: 60, ..Default::default() };
/// let b = jerk_bound(&[e], 1.0, &cfg).unwrap();
/// assert!(b.bound_mean_abs_jerk < 0.5 * b.first_order_mean_abs_jerk);
/// assert!((b.optimal_taps.iter().sum::<f64>() - 1.0).abs() < 1e-6);
/// ```
pub fn jerk_bound(events: &[Event], time_gap_s: f64, cfg: &JerkBoundConfig) -> Result<JerkBound> {
    ensure!(
        time_gap_s.is_finite() && time_gap_s > 0.0,
        "the time gap must be a positive number, got {time_gap_s}"
    );
    ensure!(
        cfg.max_samples >= 1 && cfg.gain_frequencies >= 1 && cfg.memory_per_time_gap > 1.0,
        "jerk bound settings: max_samples and gain_frequencies must be at least 1, \
         memory_per_time_gap above 1"
    );
    let dt = events.first().map_or(0.1, |e| e.dt);
    ensure!(
        time_gap_s >= dt,
        "the time gap {time_gap_s} s is shorter than the step {dt} s: no causal follower lags that little"
    );
    let taps = cfg.taps(time_gap_s, dt);
    let all = LeaderJerkRows::available(events, taps);
    let rows = LeaderJerkRows::new(events, taps, all.div_ceil(cfg.max_samples).max(1))?;
    let h = solve(&rows, time_gap_s, cfg.gain_frequencies, true)?;
    let l2_only = solve(&rows, time_gap_s, cfg.gain_frequencies, false)?;
    let first = first_order_taps(time_gap_s, dt, taps);
    let bound = mean_abs_jerk_of_taps(&rows, &h);
    let first_order = mean_abs_jerk_of_taps(&rows, &first);
    Ok(JerkBound {
        time_gap_s,
        taps,
        samples: rows.len(),
        bound_mean_abs_jerk: bound,
        first_order_mean_abs_jerk: first_order,
        bound_over_first_order: bound / first_order,
        l2_only_mean_abs_jerk: mean_abs_jerk_of_taps(&rows, &l2_only),
        max_gain: max_gain(&h, dt, 4 * cfg.gain_frequencies),
        optimal_taps: h,
    })
}

/// Minimise `(1/N) Σ u_r` over `x = (h, u)` subject to `|row_r · h| ≤ u_r`,
/// the two equalities, the step response in `[0, 1]` (with `no_overshoot`)
/// and `|H| ≤ 1`, in Clarabel's form `A x + s = b`, `s ∈ cones`.
fn solve(
    rows: &LeaderJerkRows,
    time_gap_s: f64,
    gain_frequencies: usize,
    no_overshoot: bool,
) -> Result<Vec<f64>> {
    let (k, n) = (rows.taps, rows.len());
    let vars = k + n;
    let (mut ri, mut ci, mut vals, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut push = |row: usize, col: usize, v: f64| {
        ri.push(row);
        ci.push(col);
        vals.push(v);
    };
    // Zero cone: Σ h = 1, Σ kΔT h = T.
    for j in 0..k {
        push(0, j, 1.0);
        push(1, j, (j + 1) as f64 * rows.dt_s);
    }
    b.extend([1.0, time_gap_s]);
    // Non-negative cone: ±row·h − u ≤ 0, then the step response c_m ≤ 1 and −c_m ≤ 0.
    let mut m = 2;
    for r in 0..n {
        for sign in [1.0, -1.0] {
            for (j, &x) in rows.row(r).iter().enumerate() {
                push(m, j, sign * x);
            }
            push(m, k + r, -1.0);
            b.push(0.0);
            m += 1;
        }
    }
    for last in (0..k).filter(|_| no_overshoot) {
        for (sign, rhs) in [(1.0, 1.0), (-1.0, 0.0)] {
            for j in 0..=last {
                push(m, j, sign);
            }
            b.push(rhs);
            m += 1;
        }
    }
    let nonneg = m - 2;
    // Second-order cones: (1, Re H, Im H), s = b − Ax.
    for w in gain_grid(rows.dt_s, gain_frequencies) {
        b.push(1.0);
        for j in 0..k {
            let phase = w * rows.dt_s * (j + 1) as f64;
            push(m + 1, j, -phase.cos());
            push(m + 2, j, phase.sin());
        }
        b.extend([0.0, 0.0]);
        m += 3;
    }
    let a = CscMatrix::new_from_triplets(m, vars, ri, ci, vals);
    let p = CscMatrix::zeros((vars, vars));
    let q: Vec<f64> = (0..vars)
        .map(|j| if j < k { 0.0 } else { 1.0 / n as f64 })
        .collect();
    let mut cones: Vec<SupportedConeT<f64>> = vec![ZeroConeT(2), NonnegativeConeT(nonneg)];
    cones.extend((0..gain_frequencies).map(|_| SecondOrderConeT(3)));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|e| anyhow::anyhow!("the conic solver's settings: {e}"))?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
        .map_err(|e| anyhow::anyhow!("setting up the conic programme: {e:?}"))?;
    solver.solve();
    let status = solver.solution.status;
    ensure!(
        matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved),
        "the conic solver ended with {status:?} at T = {time_gap_s} s"
    );
    Ok(solver.solution.x[..k].to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn noisy_leader(seed: u64, n: usize) -> Event {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut v = 15.0;
        let speeds: Vec<f64> = (0..n)
            .map(|_| {
                v += rng.random_range(-0.1..0.1);
                v
            })
            .collect();
        Event {
            id: seed.to_string(),
            dt: 0.1,
            gap_m: vec![20.0; n],
            follower_speed_mps: speeds.clone(),
            relative_speed_mps: vec![0.0; n],
            leader_speed_mps: speeds,
        }
    }

    #[test]
    fn the_optimal_taps_meet_every_constraint_and_beat_the_first_order_follower() {
        let events: Vec<Event> = (0..3).map(|s| noisy_leader(s, 400)).collect();
        let cfg = JerkBoundConfig {
            max_samples: 1500,
            gain_frequencies: 80,
            ..Default::default()
        };
        for t in [1.0, 1.5] {
            let b = jerk_bound(&events, t, &cfg).unwrap();
            let h = &b.optimal_taps;
            let mean: f64 = h
                .iter()
                .enumerate()
                .map(|(k, x)| (k + 1) as f64 * 0.1 * x)
                .sum();
            assert!((h.iter().sum::<f64>() - 1.0).abs() < 1e-6);
            assert!((mean - t).abs() < 1e-6, "mean lag {mean} at T = {t}");
            let mut step = 0.0;
            for x in h {
                step += x;
                assert!((-1e-6..=1.0 + 1e-6).contains(&step), "step response {step}");
            }
            assert!(b.max_gain <= 1.0 + 1e-3, "gain {}", b.max_gain);
            // The first-order follower is feasible, so the optimum is no worse;
            // dropping a condition can only lower it.
            assert!(b.bound_mean_abs_jerk <= b.first_order_mean_abs_jerk + 1e-6);
            assert!(b.l2_only_mean_abs_jerk <= b.bound_mean_abs_jerk + 1e-6);
        }
    }

    #[test]
    fn the_first_order_taps_are_feasible() {
        let h = first_order_taps(1.0, 0.1, 60);
        let mean: f64 = h
            .iter()
            .enumerate()
            .map(|(k, x)| (k + 1) as f64 * 0.1 * x)
            .sum();
        assert!((mean - 1.0).abs() < 0.02, "{mean}");
        assert!(max_gain(&h, 0.1, 400) <= 1.0 + 1e-12);
    }

    #[test]
    fn a_lag_shorter_than_one_step_is_refused() {
        let e = noisy_leader(1, 200);
        let err = jerk_bound(&[e], 0.05, &JerkBoundConfig::default()).unwrap_err();
        assert!(err.to_string().contains("shorter than the step"), "{err}");
    }
}
