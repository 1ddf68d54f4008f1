//! The command lag the blob carries (format 5): a first-order lag between
//! the network and the safety envelope,
//! `a_k = a_{k−1} + α(T)·(π(s_k) − a_{k−1})` (`docs/science.md` §9.11),
//! where `a_{k−1}` is the command sent the cycle before. The four-input
//! actor has no memory, so it cannot smooth its own command; the lag gives
//! it that memory on the ECU, and the envelope after it still acts at once.
//!
//! α depends on the desired time gap T: a smaller time gap leaves less
//! phase to spend on smoothing before the platoon stops being string
//! stable. The blob holds α as a step function of T in [`LagStage`]s; the
//! exporter writes the stages that `headway command-lag` selected.
//!
//! ```
//! use headway_firmware::policy::{CommandLag, LagStage};
//! let lag = CommandLag::from_stages(&[
//!     LagStage { up_to_time_gap_ds: 12, alpha_milli: 300 },
//!     LagStage { up_to_time_gap_ds: 20, alpha_milli: 200 },
//! ]).unwrap();
//! assert_eq!(lag.alpha_milli(10), 300);
//! assert_eq!(lag.alpha_milli(15), 200);
//! // From 0 towards -1 m/s² at T = 1.5 s: a fifth of the way.
//! assert_eq!(lag.apply(0, -1_000, 15), -200);
//! assert_eq!(CommandLag::none().apply(0, -1_000, 15), -1_000);
//! ```

use heapless::Vec;
use serde::{Deserialize, Serialize};

/// Most stages a [`CommandLag`] holds.
///
/// ```
/// assert_eq!(headway_firmware::policy::command_lag::MAX_LAG_STAGES, 8);
/// ```
pub const MAX_LAG_STAGES: usize = 8;

/// α of no lag (the command is the network's), in 1/1000.
///
/// ```
/// assert_eq!(headway_firmware::policy::command_lag::NO_LAG_MILLI, 1_000);
/// ```
pub const NO_LAG_MILLI: u16 = 1_000;

/// One step of α(T): the stage applies to the time gaps above the previous
/// stage's bound and up to its own.
///
/// ```
/// let s = headway_firmware::policy::LagStage { up_to_time_gap_ds: 15, alpha_milli: 250 };
/// assert_eq!(s.alpha_milli, 250); // α = 0.25 for T up to 1.5 s
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LagStage {
    /// The largest time gap of the stage, in the wire's 0.1 s (`TimeGap` raw).
    pub up_to_time_gap_ds: u8,
    /// α in 1/1000, 1 to [`NO_LAG_MILLI`].
    pub alpha_milli: u16,
}

impl LagStage {
    /// The stage's largest time gap, s.
    ///
    /// ```
    /// let s = headway_firmware::policy::LagStage { up_to_time_gap_ds: 15, alpha_milli: 250 };
    /// assert_eq!(s.up_to_time_gap_s(), 1.5);
    /// ```
    pub fn up_to_time_gap_s(&self) -> f64 {
        f64::from(self.up_to_time_gap_ds) / 10.0
    }

    /// α as a share (1: no lag).
    ///
    /// ```
    /// let s = headway_firmware::policy::LagStage { up_to_time_gap_ds: 15, alpha_milli: 250 };
    /// assert_eq!(s.alpha(), 0.25);
    /// ```
    pub fn alpha(&self) -> f64 {
        f64::from(self.alpha_milli) / f64::from(NO_LAG_MILLI)
    }
}

/// Why a [`CommandLag`] was refused.
///
/// ```
/// use headway_firmware::policy::{CommandLag, LagStage, command_lag::CommandLagError};
/// let e = CommandLag::from_stages(&[LagStage { up_to_time_gap_ds: 20, alpha_milli: 0 }]);
/// assert_eq!(e.unwrap_err(), CommandLagError::Alpha { stage: 0 });
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandLagError {
    /// More than [`MAX_LAG_STAGES`] stages.
    TooManyStages,
    /// A stage's α is 0 or above [`NO_LAG_MILLI`].
    Alpha {
        /// Index of the stage.
        stage: usize,
    },
    /// A stage's bound is not above the previous stage's.
    NotAscending {
        /// Index of the stage.
        stage: usize,
    },
    /// The last stage ends below the largest time gap of the domain.
    Uncovered {
        /// The last stage's bound, 0.1 s.
        up_to_ds: u8,
        /// The domain's largest time gap, 0.1 s.
        domain_max_ds: u32,
    },
}

impl core::fmt::Display for CommandLagError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::TooManyStages => write!(f, "more than {MAX_LAG_STAGES} command-lag stages"),
            Self::Alpha { stage } => {
                write!(f, "command-lag stage {stage}: α must be 0.001 to 1")
            }
            Self::NotAscending { stage } => write!(
                f,
                "command-lag stage {stage}: its time gap is not above the previous stage's"
            ),
            Self::Uncovered {
                up_to_ds,
                domain_max_ds,
            } => write!(
                f,
                "command lag ends at T = {up_to_ds} ds, below the domain's {domain_max_ds} ds"
            ),
        }
    }
}

/// α as a step function of the desired time gap; no stages is no lag.
///
/// ```
/// let lag = headway_firmware::policy::CommandLag::none();
/// assert!(lag.is_none() && lag.alpha_milli(15) == 1_000);
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CommandLag {
    /// The stages, ascending in time gap.
    pub stages: Vec<LagStage, MAX_LAG_STAGES>,
}

impl CommandLag {
    /// No lag.
    ///
    /// ```
    /// assert!(headway_firmware::policy::CommandLag::none().stages.is_empty());
    /// ```
    pub fn none() -> Self {
        Self::default()
    }

    /// A lag of `stages`, once they pass [`CommandLag::validate`] without a
    /// domain to cover.
    ///
    /// ```
    /// use headway_firmware::policy::{CommandLag, LagStage};
    /// let s = LagStage { up_to_time_gap_ds: 15, alpha_milli: 300 };
    /// assert!(CommandLag::from_stages(&[s, s]).is_err()); // not ascending
    /// ```
    pub fn from_stages(stages: &[LagStage]) -> Result<Self, CommandLagError> {
        let lag = Self {
            stages: Vec::from_slice(stages).map_err(|_| CommandLagError::TooManyStages)?,
        };
        lag.validate(None)?;
        Ok(lag)
    }

    /// Whether there is no stage (the command is the network's).
    ///
    /// ```
    /// assert!(headway_firmware::policy::CommandLag::none().is_none());
    /// ```
    pub fn is_none(&self) -> bool {
        self.stages.is_empty()
    }

    /// Check every stage: α in 0.001..=1, bounds strictly ascending, and the
    /// last bound at or above `domain_time_gaps_ds`'s largest (the
    /// controller clamps T into the domain, so every T it gives the policy
    /// has a stage).
    ///
    /// ```
    /// use headway_firmware::policy::{CommandLag, LagStage, command_lag::CommandLagError};
    /// let lag = CommandLag::from_stages(&[LagStage { up_to_time_gap_ds: 15, alpha_milli: 300 }]).unwrap();
    /// assert!(lag.validate(Some((10, 15))).is_ok());
    /// assert_eq!(lag.validate(Some((10, 20))), Err(CommandLagError::Uncovered { up_to_ds: 15, domain_max_ds: 20 }));
    /// assert!(CommandLag::none().validate(Some((10, 20))).is_ok());
    /// ```
    pub fn validate(&self, domain_time_gaps_ds: Option<(u32, u32)>) -> Result<(), CommandLagError> {
        let mut previous: Option<u8> = None;
        for (stage, s) in self.stages.iter().enumerate() {
            if s.alpha_milli == 0 || s.alpha_milli > NO_LAG_MILLI {
                return Err(CommandLagError::Alpha { stage });
            }
            if previous.is_some_and(|p| s.up_to_time_gap_ds <= p) {
                return Err(CommandLagError::NotAscending { stage });
            }
            previous = Some(s.up_to_time_gap_ds);
        }
        match (previous, domain_time_gaps_ds) {
            (Some(up_to_ds), Some((_, domain_max_ds))) if u32::from(up_to_ds) < domain_max_ds => {
                Err(CommandLagError::Uncovered {
                    up_to_ds,
                    domain_max_ds,
                })
            }
            _ => Ok(()),
        }
    }

    /// α at the time gap `time_gap_ds` (0.1 s), in 1/1000: the first stage
    /// whose bound is at or above it, the last stage beyond every bound
    /// (the controller clamps T into the domain the stages cover, so this
    /// is where a host tool without the clamp lands), [`NO_LAG_MILLI`]
    /// without stages.
    ///
    /// ```
    /// use headway_firmware::policy::{CommandLag, LagStage};
    /// let lag = CommandLag::from_stages(&[LagStage { up_to_time_gap_ds: 12, alpha_milli: 300 },
    ///     LagStage { up_to_time_gap_ds: 20, alpha_milli: 200 }]).unwrap();
    /// assert_eq!((lag.alpha_milli(12), lag.alpha_milli(13), lag.alpha_milli(25)), (300, 200, 200));
    /// assert_eq!(CommandLag::none().alpha_milli(15), 1_000);
    /// ```
    pub fn alpha_milli(&self, time_gap_ds: i32) -> u16 {
        self.stages
            .iter()
            .find(|s| time_gap_ds <= i32::from(s.up_to_time_gap_ds))
            .or(self.stages.last())
            .map_or(NO_LAG_MILLI, |s| s.alpha_milli)
    }

    /// The lagged command, milli-m/s²: `previous + α·(target − previous)`,
    /// rounded half away from zero, in integers (the same bits on every
    /// target), and at least one milli-m/s² towards a target it is not at,
    /// so that it reaches a constant command instead of stalling a
    /// rounding short of it. Never panics.
    ///
    /// ```
    /// use headway_firmware::policy::{CommandLag, LagStage};
    /// let lag = CommandLag::from_stages(&[LagStage { up_to_time_gap_ds: 20, alpha_milli: 250 }]).unwrap();
    /// assert_eq!(lag.apply(-1_000, 1_000, 15), -500);
    /// assert_eq!(lag.apply(0, 3, 15), 1); // 0.75 rounds to 1
    /// assert_eq!(lag.apply(0, -1, 15), -1); // 0.25 would round to 0
    /// assert_eq!(lag.apply(7, 7, 15), 7);
    /// assert_eq!(lag.apply(i32::MIN, i32::MAX, 15), -1_073_741_824); // no overflow
    /// ```
    pub fn apply(&self, previous_milli: i32, target_milli: i32, time_gap_ds: i32) -> i32 {
        let alpha = i64::from(self.alpha_milli(time_gap_ds));
        let gap = i64::from(target_milli) - i64::from(previous_milli);
        let step = gap * alpha;
        let rounded = (step + step.signum() * 500) / 1_000;
        let rounded = if rounded == 0 { gap.signum() } else { rounded };
        let lagged = i64::from(previous_milli) + rounded;
        i32::try_from(lagged).unwrap_or(if lagged < 0 { i32::MIN } else { i32::MAX })
    }
}
