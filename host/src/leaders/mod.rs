//! Leaders: who the platoon or the agent follows (spec section 4).
//!
//! - [`events`]: the test-set events format (`event,step,t_s,gap_m,...`), read and written;
//! - [`cf_pairs`]: the TeRyZh leader/follower pairs (feet) converted to SI;
//! - [`raw_ngsim`]: the official raw NGSIM trajectory files (US DOT columns, feet) and event extraction;
//! - [`dataset`]: `headway data build`: merge, de-duplicate against the test set, split;
//! - [`noise`]: leader speed noise for training episodes [choice];
//! - [`ou`]: the seeded Ornstein-Uhlenbeck leader used for fundamental diagrams.

pub mod cells;
pub mod cf_pairs;
pub mod dataset;
pub mod events;
pub mod noise;
pub mod ou;
pub mod raw_ngsim;

use serde::{Deserialize, Serialize};

/// One car-following event at a fixed time step, SI units, in the test-set
/// layout: per step the gap, follower speed, relative speed
/// (`leader - follower`) and leader speed.
///
/// ```
/// let e = host::leaders::Event {
///     id: "e1".into(), dt: 0.1,
///     gap_m: vec![10.0, 10.1], follower_speed_mps: vec![5.0, 5.0],
///     relative_speed_mps: vec![1.0, 1.0], leader_speed_mps: vec![6.0, 6.0],
/// };
/// assert_eq!(e.len(), 2);
/// assert!((e.duration_s() - 0.1).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Identifier (the `event` column; for the test set, 1..=403).
    pub id: String,
    /// Time step in seconds (0.1 for NGSIM).
    pub dt: f64,
    /// Bumper-to-bumper gap, m.
    pub gap_m: Vec<f64>,
    /// Follower (ego) speed, m/s.
    pub follower_speed_mps: Vec<f64>,
    /// Leader speed minus follower speed, m/s.
    pub relative_speed_mps: Vec<f64>,
    /// Leader speed, m/s.
    pub leader_speed_mps: Vec<f64>,
}

impl Event {
    /// Number of time steps.
    pub fn len(&self) -> usize {
        self.gap_m.len()
    }

    /// True when the event has no steps.
    pub fn is_empty(&self) -> bool {
        self.gap_m.is_empty()
    }

    /// Time from the first to the last step, s.
    pub fn duration_s(&self) -> f64 {
        self.len().saturating_sub(1) as f64 * self.dt
    }
}

/// A leader's speed profile at a fixed time step, as driven by a platoon's
/// first vehicle: `speed_mps[i]` and `accel_mps2[i]` at `t = i * dt`.
///
/// ```
/// let l = host::leaders::Leader { dt: 0.1, speed_mps: vec![1.0, 1.1], accel_mps2: vec![1.0, 1.0] };
/// assert_eq!(l.steps(), 2);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Leader {
    /// Time step, s.
    pub dt: f64,
    /// Speed per step, m/s.
    pub speed_mps: Vec<f64>,
    /// Acceleration per step, m/s² (the one that produced this step's speed).
    pub accel_mps2: Vec<f64>,
}

impl Leader {
    /// Number of time steps.
    pub fn steps(&self) -> usize {
        self.speed_mps.len()
    }

    /// The leader of an [`Event`]: its leader speed, with the acceleration
    /// taken as the backward difference (0 at the first step).
    pub fn from_event(e: &Event) -> Self {
        let v = e.leader_speed_mps.clone();
        let mut a = vec![0.0; v.len()];
        for i in 1..v.len() {
            a[i] = (v[i] - v[i - 1]) / e.dt;
        }
        Self {
            dt: e.dt,
            speed_mps: v,
            accel_mps2: a,
        }
    }
}
