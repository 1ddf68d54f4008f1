//! The safety envelope applied after the policy, in the shape of a panda
//! safety mode: one const table of transmit limits per [`Mode`]
//! ([`TX_LIMITS`]), a handful of rules applied in a fixed order, and every
//! intervention counted per rule and reported as a bit.
//!
//! Rules, applied each 100 ms cycle to the policy's raw command:
//! 1. **clamp** to the mode's `[a_min, a_max]` (Active: the action range
//!    `[-4, 2]` m/s² of docs/science.md §1); bits [`Interventions::CLAMP_HIGH`] and
//!    [`Interventions::CLAMP_LOW`];
//! 2. **jerk limit**: the command may move at most `jerk_max · ΔT` away from
//!    the previous *sent* command ([`Interventions::JERK`]). The mode's range
//!    wins over the jerk limit when the two disagree (a mode change, e.g.
//!    Active → Standby, releases the actuator at once);
//! 3. **TTC guard**: when the gap closes faster than the policy can stop,
//!    the command is capped at the deceleration that stops the closing
//!    before the gap falls below `s_min` ([`Interventions::TTC_GUARD`]). The
//!    guard is emergency braking: it may step past the jerk limit, and the
//!    next cycles ramp back out of it at the normal jerk limit.
//!
//! # Units: integers at the `AccelCmd` resolution
//!
//! Accelerations are `i32` milli-m/s² (0.001 m/s², the resolution of
//! `AccelCmd`), jerks milli-m/s³, speeds and gaps in the 0.01 resolution of
//! `RelSpeed` / `Gap` (cm/s, cm), times in ms. Integer arithmetic makes the
//! envelope bit-identical on the Cortex-M4F, on x86 and under QEMU without
//! any argument about float contraction or libm; all of it is checked or
//! saturating, and no path can panic.
//!
//! # Example
//!
//! ```
//! use headway_firmware::envelope::{Envelope, EnvelopeConfig, Interventions, Mode};
//!
//! let mut env = Envelope::new(EnvelopeConfig::default());
//! // The policy asks for +2 m/s² from rest: the default 5 m/s³ jerk limit
//! // lets the command rise by 0.5 m/s² per 100 ms cycle.
//! let d = env.apply(Mode::Active, 2_000, None);
//! assert_eq!(d.command_milli, 500);
//! assert!(d.interventions.contains(Interventions::JERK));
//! assert_eq!(env.counters().jerk, 1);
//! ```

use serde::{Deserialize, Serialize};

/// Acceleration in milli-m/s² (the `AccelCmd` resolution, 0.001 m/s²).
///
/// ```
/// let a: headway_firmware::envelope::MilliAccel = -1_250; // -1.25 m/s²
/// assert_eq!(a as f32 / 1000.0, -1.25);
/// ```
pub type MilliAccel = i32;

/// The controller's operating mode, the `Mode` signal of `AccelCommand`
/// (defined with the wire format; re-exported here because every row of
/// [`TX_LIMITS`] is keyed by it).
pub use crate::wire::Mode;

/// Transmit limits of one mode (one row of [`TX_LIMITS`]).
///
/// ```
/// use headway_firmware::envelope::{Mode, TX_LIMITS};
/// let active = TX_LIMITS[Mode::Active.raw() as usize].1;
/// assert_eq!((active.a_min_milli, active.a_max_milli), (-4_000, 2_000));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TxLimits {
    /// Lowest command, milli-m/s².
    pub a_min_milli: MilliAccel,
    /// Highest command, milli-m/s².
    pub a_max_milli: MilliAccel,
    /// Largest |Δa|/ΔT between two sent commands, milli-m/s³; `None`: no jerk limit.
    pub jerk_max_milli: Option<u32>,
}

/// Action range of docs/science.md §1, `[a_min, a_max] = [-4, 2]` m/s², in milli-m/s².
///
/// ```
/// assert_eq!(headway_firmware::envelope::A_MIN_MILLI, -4_000);
/// ```
pub const A_MIN_MILLI: MilliAccel = -4_000;
/// Upper end of the action range of docs/science.md §1 (2 m/s²), in milli-m/s².
///
/// ```
/// assert_eq!(headway_firmware::envelope::A_MAX_MILLI, 2_000);
/// ```
pub const A_MAX_MILLI: MilliAccel = 2_000;

/// Default jerk limit in Active: 5 m/s³ (0.5 m/s² per 100 ms cycle).
///
/// Reasoning: the reward of docs/science.md §2 normalises jerk by the full action range
/// per step, `(a_max - a_min)/ΔT = 60` m/s³, so the policy is allowed, and
/// trained, to use a large part of that; comfort for passengers is about
/// 2-3 m/s³ and ACC standards (ISO 15622) allow a few m/s³ on average. 5 m/s³
/// cuts bang-bang steps (a full -4 → 2 swing takes 1.2 s instead of one
/// cycle) while leaving the smooth commands a jerk-penalised policy produces
/// untouched, so the envelope rarely changes the policy's behaviour.
///
/// ```
/// // 0.5 m/s² per 100 ms cycle
/// assert_eq!(headway_firmware::envelope::JERK_ACTIVE_MILLI / 10, 500);
/// ```
pub const JERK_ACTIVE_MILLI: u32 = 5_000;

/// Default jerk limit of the fallback manoeuvre: 2.5 m/s³, comfort level,
/// since no driver asked for this deceleration.
///
/// ```
/// use headway_firmware::envelope::{JERK_ACTIVE_MILLI, JERK_FALLBACK_MILLI};
/// assert!(JERK_FALLBACK_MILLI < JERK_ACTIVE_MILLI);
/// ```
pub const JERK_FALLBACK_MILLI: u32 = 2_500;

/// The transmit limits per mode, opendbc style: one row per [`Mode`], in the
/// order of [`Mode::ALL`] (raw value order). These are the defaults of [`EnvelopeConfig`].
///
/// | mode | a_min | a_max | jerk |
/// |---|---|---|---|
/// | Standby | 0 | 0 | none (release at once) |
/// | Active | -4 m/s² | 2 m/s² | 5 m/s³ |
/// | Fallback | -4 m/s² | 2 m/s² | 2.5 m/s³ |
/// | Fault | 0 | 0 | none |
///
/// Fallback keeps the full range so its ramp can start from whatever the
/// policy last commanded; the manoeuvre itself aims at its configured
/// deceleration (see `controller`).
///
/// ```
/// use headway_firmware::envelope::{Mode, TX_LIMITS};
/// for (i, (mode, _)) in TX_LIMITS.iter().enumerate() {
///     assert_eq!(mode.raw(), i as i64);
/// }
/// ```
pub const TX_LIMITS: [(Mode, TxLimits); 4] = [
    (
        Mode::Standby,
        TxLimits {
            a_min_milli: 0,
            a_max_milli: 0,
            jerk_max_milli: None,
        },
    ),
    (
        Mode::Active,
        TxLimits {
            a_min_milli: A_MIN_MILLI,
            a_max_milli: A_MAX_MILLI,
            jerk_max_milli: Some(JERK_ACTIVE_MILLI),
        },
    ),
    (
        Mode::Fallback,
        TxLimits {
            a_min_milli: A_MIN_MILLI,
            a_max_milli: A_MAX_MILLI,
            jerk_max_milli: Some(JERK_FALLBACK_MILLI),
        },
    ),
    (
        Mode::Fault,
        TxLimits {
            a_min_milli: 0,
            a_max_milli: 0,
            jerk_max_milli: None,
        },
    ),
];

/// The limits of every mode, indexed by [`Mode`].
///
/// ```
/// use headway_firmware::envelope::{ModeLimits, Mode};
/// let l = ModeLimits::default();
/// assert_eq!(l.get(Mode::Standby).a_max_milli, 0);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModeLimits {
    /// Limits in [`Mode::Standby`].
    pub standby: TxLimits,
    /// Limits in [`Mode::Active`].
    pub active: TxLimits,
    /// Limits in [`Mode::Fallback`].
    pub fallback: TxLimits,
    /// Limits in [`Mode::Fault`].
    pub fault: TxLimits,
}

impl ModeLimits {
    /// The limits of `mode`.
    ///
    /// ```
    /// use headway_firmware::envelope::{ModeLimits, Mode};
    /// assert_eq!(ModeLimits::default().get(Mode::Active).a_min_milli, -4_000);
    /// ```
    pub const fn get(&self, mode: Mode) -> &TxLimits {
        match mode {
            Mode::Standby => &self.standby,
            Mode::Active => &self.active,
            Mode::Fallback => &self.fallback,
            Mode::Fault => &self.fault,
        }
    }
}

impl Default for ModeLimits {
    /// The rows of [`TX_LIMITS`].
    fn default() -> Self {
        Self {
            standby: TX_LIMITS[0].1,
            active: TX_LIMITS[1].1,
            fallback: TX_LIMITS[2].1,
            fault: TX_LIMITS[3].1,
        }
    }
}

/// Configuration of the TTC guard (rule 3).
///
/// ```
/// let g = headway_firmware::envelope::TtcGuardConfig::default();
/// assert_eq!((g.s_min_cm, g.ttc_min_ms, g.a_req_trigger_milli), (100, 1_500, 3_000));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TtcGuardConfig {
    /// Guard on or off (the other rules stay on).
    pub enabled: bool,
    /// Gap to keep at the end of the closing, cm. Default 1 m: half the
    /// standstill gap S0 = 2 m of docs/science.md §2, so a normal stop behind a leader
    /// does not trigger the guard.
    pub s_min_cm: u32,
    /// Trigger when the time to collision (docs/science.md §2's `S / (v - v_leader)`)
    /// falls below this, ms. Default 1.5 s: the usual AEB brake threshold,
    /// well under the reward's TTC_th = 4 s, which the policy itself keeps.
    pub ttc_min_ms: u32,
    /// Trigger when the required deceleration [`required_decel_milli`]
    /// reaches this, milli-m/s². Default 3 m/s²: three quarters of the
    /// policy's range (a_min = -4), past which a jerk-limited policy could
    /// no longer get there in time.
    pub a_req_trigger_milli: u32,
}

impl Default for TtcGuardConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            s_min_cm: 100,
            ttc_min_ms: 1_500,
            a_req_trigger_milli: 3_000,
        }
    }
}

/// Every limit of the envelope; `Default` gives the documented defaults.
///
/// ```
/// use headway_firmware::envelope::EnvelopeConfig;
/// let c = EnvelopeConfig::default();
/// assert!(c.enabled);
/// assert_eq!(c.cycle_ms, 100);
/// assert!(c.validate().is_ok());
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EnvelopeConfig {
    /// `false`: pass the raw command unchanged (pure policy, for experiments).
    pub enabled: bool,
    /// Control period ΔT in ms (docs/science.md §1: 0.1 s), used to turn jerk into a step.
    pub cycle_ms: u32,
    /// Transmit limits per mode (default [`TX_LIMITS`]).
    pub limits: ModeLimits,
    /// The TTC guard.
    pub ttc: TtcGuardConfig,
}

impl Default for EnvelopeConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            cycle_ms: 100,
            limits: ModeLimits::default(),
            ttc: TtcGuardConfig::default(),
        }
    }
}

/// A configuration the envelope refuses, naming the offending field.
///
/// ```
/// use headway_firmware::envelope::{ConfigError, EnvelopeConfig};
/// let mut c = EnvelopeConfig::default();
/// c.limits.active.a_min_milli = 3_000;
/// assert_eq!(c.validate(), Err(ConfigError::RangeInverted { field: "limits.active" }));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// `a_min_milli > a_max_milli` in the named row.
    RangeInverted {
        /// The row, e.g. `limits.active`.
        field: &'static str,
    },
    /// `cycle_ms` is 0.
    ZeroCycle,
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::RangeInverted { field } => {
                write!(f, "envelope config: {field}: a_min_milli > a_max_milli")
            }
            ConfigError::ZeroCycle => write!(f, "envelope config: cycle_ms must be > 0"),
        }
    }
}

impl EnvelopeConfig {
    /// Check the configuration: every range ordered, a non-zero cycle.
    ///
    /// ```
    /// use headway_firmware::envelope::{ConfigError, EnvelopeConfig};
    /// let c = EnvelopeConfig { cycle_ms: 0, ..Default::default() };
    /// assert_eq!(c.validate(), Err(ConfigError::ZeroCycle));
    /// ```
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.cycle_ms == 0 {
            return Err(ConfigError::ZeroCycle);
        }
        let rows = [
            (&self.limits.standby, "limits.standby"),
            (&self.limits.active, "limits.active"),
            (&self.limits.fallback, "limits.fallback"),
            (&self.limits.fault, "limits.fault"),
        ];
        for (row, field) in rows {
            if row.a_min_milli > row.a_max_milli {
                return Err(ConfigError::RangeInverted { field });
            }
        }
        Ok(())
    }
}

/// Bit field of the rules that changed a command (the low bits of `Faults`).
///
/// ```
/// use headway_firmware::envelope::Interventions;
/// let mut i = Interventions::NONE;
/// i.insert(Interventions::JERK);
/// assert!(i.contains(Interventions::JERK));
/// assert_eq!(i.bits(), 0b0100);
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Interventions(u8);

impl Interventions {
    /// No rule intervened.
    ///
    /// ```
    /// assert!(headway_firmware::envelope::Interventions::NONE.is_empty());
    /// ```
    pub const NONE: Self = Self(0);
    /// Rule 1: the raw command was above the mode's `a_max`.
    ///
    /// ```
    /// assert_eq!(headway_firmware::envelope::Interventions::CLAMP_HIGH.bits(), 1);
    /// ```
    pub const CLAMP_HIGH: Self = Self(0x01);
    /// Rule 1: the raw command was below the mode's `a_min`.
    ///
    /// ```
    /// assert_eq!(headway_firmware::envelope::Interventions::CLAMP_LOW.bits(), 2);
    /// ```
    pub const CLAMP_LOW: Self = Self(0x02);
    /// Rule 2: the jerk limit moved the command.
    ///
    /// ```
    /// assert_eq!(headway_firmware::envelope::Interventions::JERK.bits(), 4);
    /// ```
    pub const JERK: Self = Self(0x04);
    /// Rule 3: the TTC guard braked.
    ///
    /// ```
    /// assert_eq!(headway_firmware::envelope::Interventions::TTC_GUARD.bits(), 8);
    /// ```
    pub const TTC_GUARD: Self = Self(0x08);

    /// The raw bits.
    ///
    /// ```
    /// assert_eq!(headway_firmware::envelope::Interventions::TTC_GUARD.bits(), 8);
    /// ```
    pub const fn bits(self) -> u8 {
        self.0
    }

    /// Every bit of `other` is set in `self`.
    ///
    /// ```
    /// use headway_firmware::envelope::Interventions as I;
    /// assert!(!I::NONE.contains(I::JERK));
    /// ```
    pub const fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// Set the bits of `other`.
    ///
    /// ```
    /// use headway_firmware::envelope::Interventions as I;
    /// let mut i = I::CLAMP_LOW;
    /// i.insert(I::TTC_GUARD);
    /// assert_eq!(i.bits(), 0b1010);
    /// ```
    pub fn insert(&mut self, other: Self) {
        self.0 |= other.0;
    }

    /// No bit set.
    ///
    /// ```
    /// assert!(headway_firmware::envelope::Interventions::NONE.is_empty());
    /// ```
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// How many cycles each rule intervened, saturating at `u32::MAX`.
///
/// ```
/// let c = headway_firmware::envelope::InterventionCounters::default();
/// assert_eq!(c.total(), 0);
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InterventionCounters {
    /// Cycles with [`Interventions::CLAMP_HIGH`].
    pub clamp_high: u32,
    /// Cycles with [`Interventions::CLAMP_LOW`].
    pub clamp_low: u32,
    /// Cycles with [`Interventions::JERK`].
    pub jerk: u32,
    /// Cycles with [`Interventions::TTC_GUARD`].
    pub ttc_guard: u32,
}

impl InterventionCounters {
    /// Count the bits of one cycle.
    ///
    /// ```
    /// use headway_firmware::envelope::{InterventionCounters, Interventions as I};
    /// let mut c = InterventionCounters::default();
    /// let mut bits = I::JERK;
    /// bits.insert(I::CLAMP_HIGH);
    /// c.record(bits);
    /// assert_eq!((c.clamp_high, c.jerk, c.total()), (1, 1, 2));
    /// ```
    pub fn record(&mut self, bits: Interventions) {
        let rules = [
            (Interventions::CLAMP_HIGH, &mut self.clamp_high),
            (Interventions::CLAMP_LOW, &mut self.clamp_low),
            (Interventions::JERK, &mut self.jerk),
            (Interventions::TTC_GUARD, &mut self.ttc_guard),
        ];
        for (bit, counter) in rules {
            if bits.contains(bit) {
                *counter = counter.saturating_add(1);
            }
        }
    }

    /// Sum over all rules, saturating.
    ///
    /// ```
    /// let c = headway_firmware::envelope::InterventionCounters { jerk: 2, ttc_guard: 3, ..Default::default() };
    /// assert_eq!(c.total(), 5);
    /// ```
    pub fn total(&self) -> u32 {
        self.clamp_high
            .saturating_add(self.clamp_low)
            .saturating_add(self.jerk)
            .saturating_add(self.ttc_guard)
    }
}

/// What the TTC guard looks at: the radar's gap and relative speed.
///
/// ```
/// let g = headway_firmware::envelope::GuardInputs { gap_cm: 2_000, rel_speed_cms: -500 };
/// assert_eq!(g.gap_cm, 2_000);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GuardInputs {
    /// Bumper-to-bumper gap S, cm (`Gap`).
    pub gap_cm: i32,
    /// Δv = v_leader − v, cm/s (`RelSpeed`); negative while closing in.
    pub rel_speed_cms: i32,
}

/// The result of one cycle of the envelope.
///
/// ```
/// use headway_firmware::envelope::{Envelope, EnvelopeConfig, Mode};
/// let d = Envelope::new(EnvelopeConfig::default()).apply(Mode::Active, -100, None);
/// assert_eq!(d.command_milli, -100);
/// assert!(d.interventions.is_empty());
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decision {
    /// The command to send, milli-m/s².
    pub command_milli: MilliAccel,
    /// The rules that changed it.
    pub interventions: Interventions,
}

/// Time to collision of docs/science.md §2, `TTC = S / (v − v_leader)`, in ms, while
/// closing in (`rel_speed_cms < 0`); `None` (TTC = ∞) otherwise. A gap at or
/// below zero gives `Some(0)`. Saturates at `u32::MAX`.
///
/// ```
/// use headway_firmware::envelope::ttc_ms;
/// assert_eq!(ttc_ms(2_000, -1_000), Some(2_000)); // 20 m closing at 10 m/s
/// assert_eq!(ttc_ms(2_000, 0), None);
/// ```
pub fn ttc_ms(gap_cm: i32, rel_speed_cms: i32) -> Option<u32> {
    let closing = -i64::from(rel_speed_cms);
    if closing <= 0 {
        return None;
    }
    let gap = i64::from(gap_cm).max(0);
    let t = gap.saturating_mul(1_000) / closing;
    Some(u32::try_from(t).unwrap_or(u32::MAX))
}

/// Constant deceleration that brings the closing speed to zero before the gap
/// shrinks below `s_min`: `a_req = (v − v_leader)² / (2 (S − s_min))`, the
/// relative-motion form of the kinematics of docs/science.md §1 with the leader at
/// constant speed. In milli-m/s², rounded up; `None` while not closing in,
/// `Some(u32::MAX)` when the gap is already at or below `s_min`.
///
/// With c in cm/s and d = S − s_min in cm: `a = c²/(2d)` cm/s² = `5 c²/d` mm/s².
///
/// ```
/// use headway_firmware::envelope::required_decel_milli;
/// // closing at 10 m/s with 26 m to spare: 100 / 52 = 1.923 m/s²
/// assert_eq!(required_decel_milli(2_700, -1_000, 100), Some(1_924));
/// assert_eq!(required_decel_milli(2_700, 100, 100), None);
/// assert_eq!(required_decel_milli(100, -10, 100), Some(u32::MAX));
/// ```
pub fn required_decel_milli(gap_cm: i32, rel_speed_cms: i32, s_min_cm: u32) -> Option<u32> {
    let closing = -i64::from(rel_speed_cms);
    if closing <= 0 {
        return None;
    }
    let room = i64::from(gap_cm).saturating_sub(i64::from(s_min_cm));
    if room <= 0 {
        return Some(u32::MAX);
    }
    let num = closing.saturating_mul(closing).saturating_mul(5);
    // Round up: never ask for less than the kinematics need.
    let a = num.saturating_add(room - 1) / room;
    Some(u32::try_from(a).unwrap_or(u32::MAX))
}

/// Largest change of command per cycle for a jerk limit, milli-m/s²:
/// `jerk · ΔT`, saturating; `None` for no limit.
///
/// ```
/// assert_eq!(headway_firmware::envelope::jerk_step_milli(Some(5_000), 100), Some(500));
/// assert_eq!(headway_firmware::envelope::jerk_step_milli(None, 100), None);
/// ```
pub fn jerk_step_milli(jerk_max_milli: Option<u32>, cycle_ms: u32) -> Option<i32> {
    let jerk = jerk_max_milli?;
    let step = u64::from(jerk).saturating_mul(u64::from(cycle_ms)) / 1_000;
    Some(i32::try_from(step).unwrap_or(i32::MAX))
}

/// `x` limited to `[lo, hi]`; unlike `Ord::clamp` it cannot panic (with
/// `lo > hi` it returns `hi`, a case [`EnvelopeConfig::validate`] rejects).
fn limit(x: i32, lo: i32, hi: i32) -> i32 {
    x.max(lo).min(hi)
}

/// The envelope's state: the configuration, the last sent command (for the
/// jerk limit) and the intervention counters.
///
/// ```
/// use headway_firmware::envelope::{Envelope, EnvelopeConfig, GuardInputs, Interventions, Mode};
///
/// let mut env = Envelope::new(EnvelopeConfig::default());
/// // Closing at 10 m/s with 10 m of gap: TTC 1 s, the guard brakes at once,
/// // past the jerk limit, to the 5.6 m/s² the kinematics need, capped at a_min.
/// let radar = GuardInputs { gap_cm: 1_000, rel_speed_cms: -1_000 };
/// let d = env.apply(Mode::Active, 0, Some(radar));
/// assert_eq!(d.command_milli, -4_000);
/// assert!(d.interventions.contains(Interventions::TTC_GUARD));
/// ```
#[derive(Clone, Debug)]
pub struct Envelope {
    config: EnvelopeConfig,
    last_milli: MilliAccel,
    counters: InterventionCounters,
}

impl Envelope {
    /// A fresh envelope; the previous command starts at 0 (nothing sent yet).
    ///
    /// ```
    /// let env = headway_firmware::envelope::Envelope::new(Default::default());
    /// assert_eq!(env.last_command_milli(), 0);
    /// ```
    pub fn new(config: EnvelopeConfig) -> Self {
        Self {
            config,
            last_milli: 0,
            counters: InterventionCounters::default(),
        }
    }

    /// The configuration.
    ///
    /// ```
    /// let env = headway_firmware::envelope::Envelope::new(Default::default());
    /// assert!(env.config().enabled);
    /// ```
    pub fn config(&self) -> &EnvelopeConfig {
        &self.config
    }

    /// The last command [`Envelope::apply`] returned, milli-m/s².
    ///
    /// ```
    /// use headway_firmware::envelope::{Envelope, Mode};
    /// let mut env = Envelope::new(Default::default());
    /// env.apply(Mode::Active, -300, None);
    /// assert_eq!(env.last_command_milli(), -300);
    /// ```
    pub fn last_command_milli(&self) -> MilliAccel {
        self.last_milli
    }

    /// Start the jerk limiter from `milli` (clamped to `mode`'s range) as if
    /// it had been the last command: the controller calls it when it
    /// engages, with the measured acceleration, so the first command moves
    /// at most one jerk step from what the vehicle is doing (after an ECU
    /// reset the vehicle may be braking while a fresh envelope would start
    /// from 0). Nothing is counted.
    ///
    /// ```
    /// use headway_firmware::envelope::{Envelope, Mode};
    /// let mut env = Envelope::new(Default::default());
    /// env.seed_last_command(Mode::Active, -800);
    /// // From -0.8 m/s², the 5 m/s³ limit allows -0.3 m/s² at most.
    /// assert_eq!(env.apply(Mode::Active, 0, None).command_milli, -300);
    /// env.seed_last_command(Mode::Active, -9_000); // beyond a_min
    /// assert_eq!(env.last_command_milli(), -4_000);
    /// ```
    pub fn seed_last_command(&mut self, mode: Mode, milli: MilliAccel) {
        let limits = self.config.limits.get(mode);
        self.last_milli = limit(milli, limits.a_min_milli, limits.a_max_milli);
    }

    /// Interventions counted so far, per rule.
    ///
    /// ```
    /// use headway_firmware::envelope::{Envelope, Mode};
    /// let mut env = Envelope::new(Default::default());
    /// env.apply(Mode::Standby, 100, None); // standby allows only 0
    /// assert_eq!(env.counters().clamp_high, 1);
    /// ```
    pub fn counters(&self) -> &InterventionCounters {
        &self.counters
    }

    /// Apply the rules of `mode` to the raw command `raw_milli`; `radar` is
    /// the current, valid radar view for the TTC guard (`None`: no valid
    /// radar this cycle, the guard cannot judge). With the envelope disabled
    /// the raw command passes unchanged and nothing is counted.
    ///
    /// ```
    /// use headway_firmware::envelope::{Envelope, EnvelopeConfig, Interventions, Mode};
    /// let mut env = Envelope::new(EnvelopeConfig::default());
    /// let d = env.apply(Mode::Active, -9_000, None);
    /// // clamped to a_min, then the jerk limit from 0
    /// assert_eq!(d.command_milli, -500);
    /// assert!(d.interventions.contains(Interventions::CLAMP_LOW));
    /// ```
    pub fn apply(
        &mut self,
        mode: Mode,
        raw_milli: MilliAccel,
        radar: Option<GuardInputs>,
    ) -> Decision {
        if !self.config.enabled {
            self.last_milli = raw_milli;
            return Decision {
                command_milli: raw_milli,
                interventions: Interventions::NONE,
            };
        }
        let limits = *self.config.limits.get(mode);
        let mut bits = Interventions::NONE;

        // Rule 1: the mode's range.
        if raw_milli > limits.a_max_milli {
            bits.insert(Interventions::CLAMP_HIGH);
        }
        if raw_milli < limits.a_min_milli {
            bits.insert(Interventions::CLAMP_LOW);
        }
        let mut cmd = limit(raw_milli, limits.a_min_milli, limits.a_max_milli);

        // Rule 2: jerk, relative to the last sent command; the mode's range wins.
        if let Some(step) = jerk_step_milli(limits.jerk_max_milli, self.config.cycle_ms) {
            let lo = self.last_milli.saturating_sub(step);
            let hi = self.last_milli.saturating_add(step);
            if cmd < lo || cmd > hi {
                bits.insert(Interventions::JERK);
                cmd = limit(limit(cmd, lo, hi), limits.a_min_milli, limits.a_max_milli);
            }
        }

        // Rule 3: TTC guard, emergency braking past the jerk limit.
        if let Some(cap) = self.ttc_cap(&limits, radar) {
            if cmd > cap {
                bits.insert(Interventions::TTC_GUARD);
                cmd = cap;
            }
        }

        self.last_milli = cmd;
        self.counters.record(bits);
        Decision {
            command_milli: cmd,
            interventions: bits,
        }
    }

    /// The TTC guard's cap on the command, if it triggers: `-a_req`, but
    /// not below the mode's `a_min` (a cap only ever lowers the command, so
    /// it needs no upper bound).
    fn ttc_cap(&self, limits: &TxLimits, radar: Option<GuardInputs>) -> Option<MilliAccel> {
        let g = &self.config.ttc;
        if !g.enabled {
            return None;
        }
        let radar = radar?;
        let a_req = required_decel_milli(radar.gap_cm, radar.rel_speed_cms, g.s_min_cm)?;
        let ttc = ttc_ms(radar.gap_cm, radar.rel_speed_cms)?;
        if a_req < g.a_req_trigger_milli && ttc >= g.ttc_min_ms {
            return None;
        }
        Some(0i32.saturating_sub_unsigned(a_req).max(limits.a_min_milli))
    }
}

#[cfg(test)]
mod tests {
    //! Every rule broken on purpose, panda style, plus the boundaries of each
    //! comparison and a property test of the envelope's invariants.
    use super::*;
    use proptest::prelude::*;

    fn env() -> Envelope {
        Envelope::new(EnvelopeConfig::default())
    }

    /// An envelope whose last sent command is `last`.
    fn env_at(last: i32) -> Envelope {
        Envelope {
            last_milli: last,
            ..env()
        }
    }

    fn closing(gap_cm: i32, rel_speed_cms: i32) -> Option<GuardInputs> {
        Some(GuardInputs {
            gap_cm,
            rel_speed_cms,
        })
    }

    #[test]
    fn table_rows_are_in_mode_order_and_defaults_are_the_table() {
        for (i, (mode, row)) in TX_LIMITS.iter().enumerate() {
            assert_eq!(mode.raw(), i as i64);
            assert_eq!(Mode::ALL[i], *mode);
            assert_eq!(ModeLimits::default().get(*mode), row);
        }
        let a = ModeLimits::default().active;
        assert_eq!(
            (a.a_min_milli, a.a_max_milli, a.jerk_max_milli),
            (-4_000, 2_000, Some(5_000))
        );
        let f = ModeLimits::default().fallback;
        assert_eq!(f.jerk_max_milli, Some(2_500));
        assert_eq!(ModeLimits::default().fault.a_min_milli, 0);
        assert_eq!(ModeLimits::default().standby.a_min_milli, 0);
    }

    #[test]
    fn command_above_a_max_is_clamped() {
        let mut e = env_at(1_900);
        let d = e.apply(Mode::Active, 2_300, None);
        assert_eq!(d.command_milli, 2_000);
        assert_eq!(d.interventions, Interventions::CLAMP_HIGH);
        assert_eq!(e.counters().clamp_high, 1);
        assert_eq!(e.counters().total(), 1);
    }

    #[test]
    fn command_below_a_min_is_clamped() {
        let mut e = env_at(-3_900);
        let d = e.apply(Mode::Active, -4_001, None);
        assert_eq!(d.command_milli, -4_000);
        assert_eq!(d.interventions, Interventions::CLAMP_LOW);
        assert_eq!(e.counters().clamp_low, 1);
        assert_eq!(e.counters().total(), 1);
    }

    #[test]
    fn commands_at_the_range_ends_pass() {
        let mut e = env_at(2_000);
        assert_eq!(
            e.apply(Mode::Active, 2_000, None).interventions,
            Interventions::NONE
        );
        let mut e = env_at(-4_000);
        let d = e.apply(Mode::Active, -4_000, None);
        assert_eq!(
            (d.command_milli, d.interventions),
            (-4_000, Interventions::NONE)
        );
    }

    #[test]
    fn jerk_step_too_large_is_limited_both_ways() {
        let mut e = env();
        let d = e.apply(Mode::Active, 501, None);
        assert_eq!(d.command_milli, 500);
        assert_eq!(d.interventions, Interventions::JERK);
        let d = e.apply(Mode::Active, -2_000, None);
        assert_eq!(d.command_milli, 0);
        assert_eq!(d.interventions, Interventions::JERK);
        assert_eq!(e.counters().jerk, 2);
        assert_eq!(e.last_command_milli(), 0);
    }

    #[test]
    fn jerk_step_exactly_at_the_limit_passes() {
        let mut e = env();
        let d = e.apply(Mode::Active, 500, None);
        assert_eq!(
            (d.command_milli, d.interventions),
            (500, Interventions::NONE)
        );
        let d = e.apply(Mode::Active, 0, None);
        assert_eq!((d.command_milli, d.interventions), (0, Interventions::NONE));
        assert_eq!(e.counters().total(), 0);
    }

    #[test]
    fn fallback_uses_its_own_jerk_limit() {
        let mut e = env();
        let d = e.apply(Mode::Fallback, -3_000, None);
        assert_eq!(d.command_milli, -250);
        assert!(d.interventions.contains(Interventions::JERK));
    }

    #[test]
    fn jerk_limit_follows_the_cycle_time() {
        let mut e = Envelope::new(EnvelopeConfig {
            cycle_ms: 50,
            ..Default::default()
        });
        assert_eq!(e.apply(Mode::Active, 2_000, None).command_milli, 250);
    }

    #[test]
    fn clamp_and_jerk_both_flag() {
        let mut e = env();
        let d = e.apply(Mode::Active, 5_000, None);
        assert_eq!(d.command_milli, 500);
        assert!(d.interventions.contains(Interventions::CLAMP_HIGH));
        assert!(d.interventions.contains(Interventions::JERK));
        assert_eq!(d.interventions.bits(), 0b0101);
        assert_eq!(e.counters().total(), 2);
    }

    #[test]
    fn mode_range_wins_over_the_jerk_limit() {
        let mut e = env_at(-3_000);
        // Disengage: standby releases the actuator at once.
        let d = e.apply(Mode::Standby, 0, None);
        assert_eq!(d.command_milli, 0);
        let mut e = env_at(-3_000);
        let d = e.apply(Mode::Fault, -3_000, None);
        assert_eq!(d.command_milli, 0);
        assert!(d.interventions.contains(Interventions::CLAMP_LOW));
        // A tightened active range after a large command.
        let mut cfg = EnvelopeConfig::default();
        cfg.limits.active.a_max_milli = 1_000;
        let mut e = Envelope {
            config: cfg,
            last_milli: 2_000,
            counters: Default::default(),
        };
        let d = e.apply(Mode::Active, 2_000, None);
        assert_eq!(d.command_milli, 1_000);
        assert!(d.interventions.contains(Interventions::JERK));
    }

    #[test]
    fn standby_allows_only_zero() {
        let mut e = env();
        let d = e.apply(Mode::Standby, -1, None);
        assert_eq!(
            (d.command_milli, d.interventions),
            (0, Interventions::CLAMP_LOW)
        );
        let d = e.apply(Mode::Standby, 0, None);
        assert_eq!((d.command_milli, d.interventions), (0, Interventions::NONE));
    }

    #[test]
    fn ttc_guard_triggers_on_required_deceleration() {
        // 20 m/s closing, 80 m gap: TTC 4 s (no trigger), a_req = 400/158 = 2.532 m/s².
        // Lower the trigger so a_req alone triggers.
        let mut cfg = EnvelopeConfig::default();
        cfg.ttc.a_req_trigger_milli = 2_532;
        let mut e = Envelope::new(cfg);
        let d = e.apply(Mode::Active, 0, closing(8_000, -2_000));
        assert_eq!(d.command_milli, -2_532);
        assert_eq!(d.interventions, Interventions::TTC_GUARD);
        assert_eq!(e.counters().ttc_guard, 1);
        // One milli above a_req: no trigger.
        cfg.ttc.a_req_trigger_milli = 2_533;
        let mut e = Envelope::new(cfg);
        assert_eq!(
            e.apply(Mode::Active, 0, closing(8_000, -2_000))
                .interventions,
            Interventions::NONE
        );
    }

    #[test]
    fn ttc_guard_triggers_on_time_to_collision() {
        // 5 m/s closing, 7.45 m: TTC 1.49 s < 1.5 s, a_req = 25/12.9 = 1.938 m/s².
        let mut e = env();
        let d = e.apply(Mode::Active, 300, closing(745, -500));
        assert_eq!(d.command_milli, -1_938);
        assert_eq!(d.interventions, Interventions::TTC_GUARD);
        // TTC exactly 1.5 s: no trigger.
        let mut e = env();
        let d = e.apply(Mode::Active, 300, closing(750, -500));
        assert_eq!(
            (d.command_milli, d.interventions),
            (300, Interventions::NONE)
        );
    }

    #[test]
    fn ttc_guard_exceeds_the_jerk_limit_and_stops_at_a_min() {
        let mut e = env_at(1_000);
        let d = e.apply(Mode::Active, 1_000, closing(1_000, -1_000));
        assert_eq!(d.command_milli, -4_000);
        assert_eq!(d.interventions, Interventions::TTC_GUARD);
        // Released: ramps back at the jerk limit.
        let d = e.apply(Mode::Active, 1_000, closing(5_000, 0));
        assert_eq!(d.command_milli, -3_500);
        assert_eq!(d.interventions, Interventions::JERK);
    }

    #[test]
    fn ttc_guard_inside_s_min_brakes_fully() {
        let mut e = env();
        let d = e.apply(Mode::Active, 0, closing(100, -1));
        assert_eq!(d.command_milli, -4_000);
        let mut e = env();
        let d = e.apply(Mode::Active, 0, closing(-50, -1));
        assert_eq!(d.command_milli, -4_000);
    }

    #[test]
    fn ttc_guard_never_raises_a_command() {
        let mut e = env_at(-4_000);
        let d = e.apply(Mode::Active, -4_000, closing(745, -500));
        assert_eq!(
            (d.command_milli, d.interventions),
            (-4_000, Interventions::NONE)
        );
        // exactly at the cap: not an intervention
        let mut e = env_at(-1_938);
        let d = e.apply(Mode::Active, -1_938, closing(745, -500));
        assert_eq!(
            (d.command_milli, d.interventions),
            (-1_938, Interventions::NONE)
        );
    }

    #[test]
    fn ttc_guard_quiet_without_radar_when_opening_or_disabled() {
        let mut e = env();
        assert_eq!(
            e.apply(Mode::Active, 0, None).interventions,
            Interventions::NONE
        );
        assert_eq!(
            e.apply(Mode::Active, 0, closing(50, 0)).interventions,
            Interventions::NONE
        );
        assert_eq!(
            e.apply(Mode::Active, 0, closing(50, 300)).interventions,
            Interventions::NONE
        );
        let mut cfg = EnvelopeConfig::default();
        cfg.ttc.enabled = false;
        let mut e = Envelope::new(cfg);
        let d = e.apply(Mode::Active, 0, closing(100, -1_000));
        assert_eq!((d.command_milli, d.interventions), (0, Interventions::NONE));
    }

    #[test]
    fn ttc_guard_cannot_actuate_in_standby() {
        let mut e = env();
        let d = e.apply(Mode::Standby, 0, closing(100, -1_000));
        assert_eq!((d.command_milli, d.interventions), (0, Interventions::NONE));
    }

    #[test]
    fn ttc_guard_respects_a_weaker_mode_floor() {
        let mut cfg = EnvelopeConfig::default();
        cfg.limits.fallback.a_min_milli = -3_000;
        let mut e = Envelope::new(cfg);
        let d = e.apply(Mode::Fallback, 0, closing(100, -1_000));
        assert_eq!(d.command_milli, -3_000);
    }

    #[test]
    fn disabled_envelope_passes_the_raw_policy() {
        let mut e = Envelope::new(EnvelopeConfig {
            enabled: false,
            ..Default::default()
        });
        for raw in [2_000, -4_000, 9_999, -9_999, 0, 123] {
            let d = e.apply(Mode::Active, raw, closing(100, -1_000));
            assert_eq!(
                (d.command_milli, d.interventions),
                (raw, Interventions::NONE)
            );
            assert_eq!(e.last_command_milli(), raw);
        }
        assert_eq!(e.apply(Mode::Standby, 77, None).command_milli, 77);
        assert_eq!(e.counters().total(), 0);
    }

    #[test]
    fn validate_names_each_row() {
        type Row = fn(&mut ModeLimits) -> &mut TxLimits;
        let rows: [(Row, &str); 4] = [
            (|l| &mut l.standby, "limits.standby"),
            (|l| &mut l.active, "limits.active"),
            (|l| &mut l.fallback, "limits.fallback"),
            (|l| &mut l.fault, "limits.fault"),
        ];
        for (row, field) in rows {
            let mut c = EnvelopeConfig::default();
            let r = row(&mut c.limits);
            r.a_min_milli = r.a_max_milli.saturating_add(1);
            assert_eq!(c.validate(), Err(ConfigError::RangeInverted { field }));
            let r = row(&mut c.limits);
            r.a_min_milli = r.a_max_milli;
            assert_eq!(c.validate(), Ok(()));
        }
        assert_eq!(
            EnvelopeConfig {
                cycle_ms: 0,
                ..Default::default()
            }
            .validate(),
            Err(ConfigError::ZeroCycle)
        );
        assert_eq!(
            EnvelopeConfig {
                cycle_ms: 1,
                ..Default::default()
            }
            .validate(),
            Ok(())
        );
    }

    #[test]
    fn config_error_messages_name_the_field() {
        extern crate std;
        use std::string::ToString;
        let e = ConfigError::RangeInverted {
            field: "limits.fault",
        }
        .to_string();
        assert_eq!(
            e,
            "envelope config: limits.fault: a_min_milli > a_max_milli"
        );
        assert_eq!(
            ConfigError::ZeroCycle.to_string(),
            "envelope config: cycle_ms must be > 0"
        );
    }

    #[test]
    fn kinematics_helpers_at_their_edges() {
        assert_eq!(ttc_ms(745, -500), Some(1_490));
        assert_eq!(ttc_ms(-5, -500), Some(0));
        assert_eq!(ttc_ms(100, 0), None);
        assert_eq!(ttc_ms(100, 1), None);
        assert_eq!(ttc_ms(i32::MAX, -1), Some(u32::MAX));
        // exact division is not rounded up
        assert_eq!(required_decel_milli(300, -200, 100), Some(1_000));
        assert_eq!(required_decel_milli(301, -200, 100), Some(996));
        assert_eq!(required_decel_milli(101, -10, 100), Some(500));
        assert_eq!(required_decel_milli(101, -30_000, 100), Some(u32::MAX));
        assert_eq!(required_decel_milli(99, -10, 100), Some(u32::MAX));
        assert_eq!(required_decel_milli(100, 0, 100), None);
        assert_eq!(
            required_decel_milli(i32::MIN, i32::MIN, u32::MAX),
            Some(u32::MAX)
        );
        assert_eq!(jerk_step_milli(Some(u32::MAX), u32::MAX), Some(i32::MAX));
        assert_eq!(jerk_step_milli(Some(1_999), 1), Some(1));
        assert_eq!(jerk_step_milli(Some(0), 100), Some(0));
    }

    #[test]
    fn counters_saturate_and_bits_combine() {
        let mut c = InterventionCounters {
            clamp_low: u32::MAX,
            ..Default::default()
        };
        let mut b = Interventions::CLAMP_LOW;
        b.insert(Interventions::TTC_GUARD);
        c.record(b);
        assert_eq!(
            (c.clamp_low, c.ttc_guard, c.clamp_high, c.jerk),
            (u32::MAX, 1, 0, 0)
        );
        assert_eq!(c.total(), u32::MAX);
        assert!(b.contains(Interventions::TTC_GUARD) && b.contains(Interventions::CLAMP_LOW));
        assert!(!b.contains(Interventions::JERK));
        assert!(!b.is_empty());
        assert_eq!(Interventions::CLAMP_HIGH.bits(), 1);
        assert_eq!(Interventions::CLAMP_LOW.bits(), 2);
        let s = InterventionCounters {
            clamp_high: 1,
            clamp_low: 2,
            jerk: 4,
            ttc_guard: 8,
        };
        assert_eq!(s.total(), 15);
    }

    #[test]
    fn extreme_last_commands_do_not_overflow() {
        let mut cfg = EnvelopeConfig::default();
        cfg.limits.active = TxLimits {
            a_min_milli: i32::MIN,
            a_max_milli: i32::MAX,
            jerk_max_milli: Some(u32::MAX),
        };
        let mut e = Envelope {
            config: cfg,
            last_milli: i32::MAX,
            counters: Default::default(),
        };
        assert_eq!(
            e.apply(Mode::Active, i32::MIN, closing(i32::MIN, i32::MIN))
                .command_milli,
            i32::MIN
        );
        assert_eq!(
            e.apply(Mode::Active, i32::MAX, None).command_milli,
            i32::MIN + 429_496_729
        );
    }

    proptest! {
        #[test]
        fn invariants_hold_for_any_input(
            raws in proptest::collection::vec(-10_000i32..10_000, 1..40),
            gaps in proptest::collection::vec(-500i32..20_000, 40),
            rels in proptest::collection::vec(-3_000i32..3_000, 40),
            modes in proptest::collection::vec(0usize..4, 40),
        ) {
            let mut e = env();
            for (i, raw) in raws.iter().enumerate() {
                let mode = Mode::ALL[modes[i]];
                let radar = closing(gaps[i], rels[i]);
                let last = e.last_command_milli();
                let d = e.apply(mode, *raw, radar);
                let l = ModeLimits::default();
                let l = l.get(mode);
                prop_assert!(d.command_milli >= l.a_min_milli && d.command_milli <= l.a_max_milli);
                if let Some(step) = jerk_step_milli(l.jerk_max_milli, 100) {
                    let moved = (d.command_milli - last).abs();
                    let in_range = last >= l.a_min_milli && last <= l.a_max_milli;
                    prop_assert!(moved <= step || d.interventions.contains(Interventions::TTC_GUARD) || !in_range);
                }
                // No intervention leaves the command as the policy asked;
                // a changed command is always reported. (Not the converse:
                // the jerk limit can hold a command back and the TTC guard
                // cap it at exactly the raw value again, both reported.)
                if d.interventions.is_empty() {
                    prop_assert_eq!(d.command_milli, *raw);
                }
                if d.command_milli != *raw {
                    prop_assert!(!d.interventions.is_empty());
                }
            }
        }
    }
}
