//! The metrics of followed events (`headway eval`, the fuel comparison's
//! runs): collisions (a gap `S ≤ 0` at any sample, counted, never
//! clamped), the smallest gap and TTC, mean |jerk| and mean time gap, per
//! event and over all events.

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::leaders::Event;
use crate::models::{CarFollowingModel, PolicyInfo};
use crate::platoon::{simulate_events, EventRun};
use crate::reward::ttc;

/// Settings of the metrics.
///
/// ```
/// assert_eq!(headway_sim::eval::EvalConfig::default().time_gap_min_speed_mps, 1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// The time gap `S / v` is averaged over samples with `v` above this,
    /// m/s \[choice]: near standstill `S / v` is unbounded and says nothing
    /// about the headway kept.
    pub time_gap_min_speed_mps: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            time_gap_min_speed_mps: 1.0,
        }
    }
}

/// One event's metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventEval {
    /// Event id.
    pub event: String,
    /// Samples followed (fewer than the event's if it collided).
    pub steps: usize,
    /// Time of the first sample with `S ≤ 0`, s.
    pub collision_t_s: Option<f64>,
    /// Smallest gap, m.
    pub min_gap_m: f64,
    /// Smallest TTC while closing in, s (`None`: never closing in).
    pub min_ttc_s: Option<f64>,
    /// Mean |jerk| `|a_t - a_{t-1}| / ΔT`, m/s³ (the first step from the
    /// event's initial acceleration 0, docs/science.md §2).
    pub mean_abs_jerk: f64,
    /// Mean time gap `S / v` over samples with `v` above the threshold, s.
    pub mean_time_gap_s: Option<f64>,
}

/// The metrics of a policy over followed episodes: `eval.json` (without
/// its provenance), `reproduce`'s fuel runs, and a training run's
/// validation evaluations and IDM baseline (`headway_rl::td3::evaluate`).
/// A field that does not apply is absent from the JSON, never `inf` or a
/// made-up value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// The policy run.
    pub policy: PolicyInfo,
    /// Desired time gap T, s; `None` when every event was followed at
    /// several (a training run's validation, at each T of `env.time_gaps_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_gap_s: Option<f64>,
    /// Events followed.
    pub events: usize,
    /// Episodes followed: every event once at each T (`events` at one T).
    pub episodes: usize,
    /// Episodes with a collision (gap ≤ 0).
    pub collisions: usize,
    /// Smallest gap over all episodes, m.
    pub min_gap_m: f64,
    /// Smallest TTC over all episodes, s (`None`: never closing in).
    pub min_ttc_s: Option<f64>,
    /// Mean |jerk| over all steps of all episodes, m/s³.
    pub mean_abs_jerk: f64,
    /// Mean time gap over all qualifying samples, s (`None`: none qualified).
    pub mean_time_gap_s: Option<f64>,
    /// Mean episode reward (`docs/science.md` §2), where the episodes ran
    /// in the RL environment (`None`: the platoon simulation of `headway
    /// eval` and `reproduce`, which computes no reward).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_reward: Option<f64>,
    /// Per event (empty: not kept).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_event: Vec<EventEval>,
}

/// Metrics of one followed event.
///
/// ```
/// use headway_sim::platoon::EventRun;
/// let run = EventRun { event_id: "1".into(), dt: 0.1, time_gap_s: 1.5,
///     speed_mps: vec![10.0, 10.1, 10.1], accel_mps2: vec![0.0, 1.0, 0.0],
///     gap_m: vec![20.0, 19.0, 18.0], rel_speed_mps: vec![-1.0, -1.0, -1.0],
///     leader_speed_mps: vec![9.0, 9.1, 9.1], collision_step: None };
/// let e = headway_sim::eval::event_eval(&run, &Default::default());
/// assert_eq!(e.min_gap_m, 18.0);
/// assert!((e.mean_abs_jerk - 10.0).abs() < 1e-9); // |1-0|/0.1 and |0-1|/0.1
/// assert!((e.min_ttc_s.unwrap() - 18.0).abs() < 1e-9);
/// ```
pub fn event_eval(run: &EventRun, cfg: &EvalConfig) -> EventEval {
    let (jerk_sum, jerk_n) = jerk_sum(run, 1);
    let mut min_ttc = f64::INFINITY;
    let (mut tg_sum, mut tg_n) = (0.0, 0usize);
    for i in 0..run.len() {
        min_ttc = min_ttc.min(ttc(run.gap_m[i], run.speed_mps[i], run.leader_speed_mps[i]));
        if run.speed_mps[i] > cfg.time_gap_min_speed_mps {
            tg_sum += run.gap_m[i] / run.speed_mps[i];
            tg_n += 1;
        }
    }
    EventEval {
        event: run.event_id.clone(),
        steps: run.len(),
        collision_t_s: run.collision_step.map(|s| s as f64 * run.dt),
        min_gap_m: run.gap_m.iter().copied().fold(f64::INFINITY, f64::min),
        min_ttc_s: min_ttc.is_finite().then_some(min_ttc),
        mean_abs_jerk: if jerk_n > 0 {
            jerk_sum / jerk_n as f64
        } else {
            0.0
        },
        mean_time_gap_s: (tg_n > 0).then(|| tg_sum / tg_n as f64),
    }
}

/// Σ |a_i − a_{i−1}| / ΔT over samples i ≥ `from` (at least 1), and their count.
fn jerk_sum(run: &EventRun, from: usize) -> (f64, usize) {
    let a = &run.accel_mps2;
    let from = from.max(1).min(a.len());
    let s = a[from - 1..]
        .windows(2)
        .map(|w| (w[1] - w[0]).abs() / run.dt)
        .sum::<f64>();
    (s, a.len().saturating_sub(from))
}

/// Mean |jerk| of simulated runs over the samples from `from` on in each
/// run (the jerk of [`EventEval::mean_abs_jerk`]; `from = 1`: every sample,
/// as [`summarise`]). `headway jerk-floor` takes `from = K + 2`, the samples
/// that `crate::jerk_bound` covers.
///
/// ```
/// use headway_sim::platoon::EventRun;
/// let run = EventRun { event_id: "1".into(), dt: 0.1, time_gap_s: 1.5,
///     speed_mps: vec![10.0; 4], accel_mps2: vec![0.0, 1.0, 1.0, 0.0],
///     gap_m: vec![20.0; 4], rel_speed_mps: vec![0.0; 4],
///     leader_speed_mps: vec![10.0; 4], collision_step: None };
/// let j = headway_sim::eval::mean_abs_jerk_from(&[run], 2);
/// assert!((j - 5.0).abs() < 1e-9); // samples 2 and 3: 0 and 10
/// ```
pub fn mean_abs_jerk_from(runs: &[EventRun], from: usize) -> f64 {
    let (sum, count) = runs
        .iter()
        .map(|r| jerk_sum(r, from))
        .fold((0.0, 0), |(s, n), (a, b)| (s + a, n + b));
    if count > 0 {
        sum / count as f64
    } else {
        0.0
    }
}

/// Follow every event with `model` at time gap `time_gap_s` and measure.
pub fn evaluate(
    model: &mut dyn CarFollowingModel,
    policy: PolicyInfo,
    events: &[Event],
    time_gap_s: f64,
    cfg: &EvalConfig,
) -> Result<EvalSummary> {
    anyhow::ensure!(!events.is_empty(), "no events to follow");
    let runs = simulate_events(model, events, time_gap_s)?;
    Ok(summarise(policy, &runs, time_gap_s, cfg))
}

/// The metrics of already simulated runs.
pub fn summarise(
    policy: PolicyInfo,
    runs: &[EventRun],
    time_gap_s: f64,
    cfg: &EvalConfig,
) -> EvalSummary {
    let per_event: Vec<EventEval> = runs.iter().map(|r| event_eval(r, cfg)).collect();
    let (mut ts, mut tn) = (0.0, 0usize);
    for r in runs {
        for (g, v) in r.gap_m.iter().zip(&r.speed_mps) {
            if *v > cfg.time_gap_min_speed_mps {
                ts += g / v;
                tn += 1;
            }
        }
    }
    EvalSummary {
        policy,
        time_gap_s: Some(time_gap_s),
        events: runs.len(),
        episodes: runs.len(),
        collisions: per_event
            .iter()
            .filter(|e| e.collision_t_s.is_some())
            .count(),
        min_gap_m: per_event
            .iter()
            .map(|e| e.min_gap_m)
            .fold(f64::INFINITY, f64::min),
        min_ttc_s: per_event
            .iter()
            .filter_map(|e| e.min_ttc_s)
            .min_by(f64::total_cmp),
        mean_abs_jerk: mean_abs_jerk_from(runs, 1),
        mean_time_gap_s: (tn > 0).then(|| ts / tn as f64),
        mean_reward: None,
        per_event,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(id: &str, gap0: f64, v0: f64, vl: Vec<f64>) -> Event {
        let n = vl.len();
        Event {
            id: id.into(),
            dt: 0.1,
            gap_m: vec![gap0; n],
            follower_speed_mps: vec![v0; n],
            relative_speed_mps: vl.iter().map(|l| l - v0).collect(),
            leader_speed_mps: vl,
        }
    }

    /// Never brakes.
    struct Blind;
    impl CarFollowingModel for Blind {
        fn name(&self) -> &str {
            "blind"
        }
        fn accelerations(&mut self, _: &crate::models::BatchInputs<'_>, out: &mut [f64]) {
            out.fill(1.0);
        }
    }

    #[test]
    fn collisions_are_counted_and_idm_is_safe() {
        let stop: Vec<f64> = (0..200).map(|i| (15.0 - 0.2 * i as f64).max(0.0)).collect();
        let events = vec![
            event("a", 20.0, 15.0, stop),
            event("b", 30.0, 10.0, vec![10.0; 100]),
        ];
        let info = PolicyInfo {
            kind: "x".into(),
            path: None,
            detail: serde_json::Value::Null,
        };
        let cfg = EvalConfig::default();
        let s = evaluate(&mut Blind, info.clone(), &events, 1.5, &cfg).unwrap();
        assert_eq!(s.collisions, 2, "{:?}", s.per_event);
        assert!(s.min_gap_m <= 0.0);
        let mut idm = crate::models::idm::Idm::new(crate::models::idm::IdmParams::spec()).unwrap();
        let s = evaluate(&mut idm, info, &events, 1.5, &cfg).unwrap();
        assert_eq!(s.collisions, 0);
        assert!(s.min_gap_m > 0.0 && s.min_ttc_s.unwrap() > 0.0);
        assert_eq!(s.per_event.len(), 2);
        assert_eq!(s.per_event[1].steps, 100);
        assert!(s.mean_time_gap_s.unwrap() > 1.0);
    }
}
