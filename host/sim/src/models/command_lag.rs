//! The command lag of `docs/science.md` §9.11 in float: a first-order lag
//! after a model, `a_k = a_{k−1} + α(T)·(π(s_k) − a_{k−1})`, with α(T) the
//! step function a blob carries ([`CommandLag`]). The firmware applies the
//! same lag in integers between the network and the envelope; this is the
//! float policy's copy, so float and firmware are the same controller
//! while the envelope does not act (the firmware lags from the command it
//! sent, after the envelope; the float policy has no envelope).
//!
//! ```
//! use headway_firmware::policy::{CommandLag, LagStage};
//! use headway_sim::models::{command_lag::CommandLagged, idm::{Idm, IdmParams}, BatchInputs, CarFollowingModel};
//! let lag = CommandLag::from_stages(&[LagStage { up_to_time_gap_ds: 20, alpha_milli: 250 }]).unwrap();
//! let mut lagged = CommandLagged::new(Idm::new(IdmParams::spec()).unwrap(), lag);
//! let mut bare = Idm::new(IdmParams::spec()).unwrap();
//! let input = BatchInputs { speed_mps: &[10.0], rel_speed_mps: &[-3.0], gap_m: &[15.0], time_gap_s: &[1.5] };
//! let (mut a, mut b) = ([0.0], [0.0]);
//! lagged.accelerations(&input, &mut a);
//! bare.accelerations(&input, &mut b);
//! assert!((a[0] - 0.25 * b[0]).abs() < 1e-12); // a quarter of the way from 0
//! ```

use headway_firmware::policy::command_lag::NO_LAG_MILLI;
use headway_firmware::policy::CommandLag;

use super::{BatchInputs, CarFollowingModel};

/// One step of the lag: `previous + α·(target − previous)` (α = 1: the
/// target itself).
///
/// ```
/// assert_eq!(headway_sim::models::command_lag::lagged_command(-1.0, 1.0, 0.25), -0.5);
/// ```
pub fn lagged_command(previous: f64, target: f64, alpha: f64) -> f64 {
    previous + alpha * (target - previous)
}

/// The desired time gap `time_gap_s` in the wire's 0.1 s (`TimeGap` raw),
/// the unit the lag's stages are given in.
///
/// ```
/// assert_eq!(headway_sim::models::command_lag::time_gap_ds(1.5), 15);
/// assert_eq!(headway_sim::models::command_lag::time_gap_ds(1.2499), 12);
/// ```
pub fn time_gap_ds(time_gap_s: f64) -> i32 {
    (time_gap_s * 10.0).round() as i32
}

/// α of `lag` at the time gap `time_gap_s`, as a share (1: no lag).
///
/// ```
/// use headway_firmware::policy::{CommandLag, LagStage};
/// let lag = CommandLag::from_stages(&[LagStage { up_to_time_gap_ds: 12, alpha_milli: 300 }]).unwrap();
/// assert_eq!(headway_sim::models::command_lag::alpha_at(&lag, 1.0), 0.3);
/// assert_eq!(headway_sim::models::command_lag::alpha_at(&lag, 2.0), 0.3); // the last stage beyond it
/// assert_eq!(headway_sim::models::command_lag::alpha_at(&CommandLag::none(), 1.0), 1.0);
/// ```
pub fn alpha_at(lag: &CommandLag, time_gap_s: f64) -> f64 {
    f64::from(lag.alpha_milli(time_gap_ds(time_gap_s))) / f64::from(NO_LAG_MILLI)
}

/// A model followed by the command lag; each batch position keeps its
/// previous command (0 before its first step: the firmware starts from the
/// measured acceleration, which every simulation here starts at 0).
#[derive(Debug, Clone)]
pub struct CommandLagged<M> {
    inner: M,
    lag: CommandLag,
    previous_mps2: Vec<f64>,
}

impl<M> CommandLagged<M> {
    /// `inner` followed by `lag`.
    ///
    /// ```
    /// use headway_sim::models::{command_lag::CommandLagged, idm::{Idm, IdmParams}, CarFollowingModel};
    /// let m = CommandLagged::new(Idm::new(IdmParams::spec()).unwrap(), Default::default());
    /// assert_eq!(m.name(), "idm");
    /// ```
    pub fn new(inner: M, lag: CommandLag) -> Self {
        Self {
            inner,
            lag,
            previous_mps2: Vec::new(),
        }
    }
}

impl<M: CarFollowingModel> CarFollowingModel for CommandLagged<M> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn accelerations(&mut self, input: &BatchInputs<'_>, out: &mut [f64]) {
        self.inner.accelerations(input, out);
        self.previous_mps2.resize(out.len(), 0.0);
        for ((a, previous), &t) in out
            .iter_mut()
            .zip(&mut self.previous_mps2)
            .zip(input.time_gap_s)
        {
            *a = lagged_command(*previous, *a, alpha_at(&self.lag, t));
            *previous = *a;
        }
    }
}
