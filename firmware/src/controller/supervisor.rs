//! The pure mode logic of the controller: one call per 100 ms cycle with the
//! inputs that passed their E2E checks, one command out. No frames, no
//! clocks: [`super::Controller`] wraps it with the wire format, the E2E
//! receivers and the policy blob.
//!
//! ```text
//!            Engage ∧ radar ok ∧ ego ok
//!  Standby ───────────────────────────────► Active ◄──────────┐
//!     ▲  ▲                                    │               │ N consecutive
//!     │  └──────── Engage cleared ────────────┤               │ good cycles
//!     │                                       │ input lost    │
//!     │                                       ▼               │
//!     └────────── Engage cleared ────────── Fallback ─────────┘
//!                                          (decelerate to standstill)
//!  Fault (bad blob or config): never leaves, never actuates.
//! ```
//!
//! ```
//! use headway_firmware::controller::{AccelPolicy, ControllerConfig, CycleInputs, EgoInput,
//!     PolicyState, RadarInput, Supervisor};
//! use headway_firmware::envelope::Mode;
//!
//! /// A constant policy, for the example.
//! struct Coast;
//! impl AccelPolicy for Coast {
//!     fn accel_milli(&mut self, _s: &PolicyState) -> Option<i32> { Some(-200) }
//! }
//!
//! let mut sup = Supervisor::new(ControllerConfig::default(), true);
//! let inputs = CycleInputs {
//!     radar: Some(RadarInput { gap_cm: Some(3_000), rel_speed_cms: 0 }),
//!     ego: Some(EgoInput { accel_milli: 0, speed_cms: 1_500, time_gap_ds: 15, engage: true }),
//! };
//! let out = sup.step(&inputs, &mut Coast);
//! assert_eq!((out.mode, out.command_milli), (Mode::Active, -200));
//! // Radar lost: fallback, ramping towards the fallback deceleration.
//! let out = sup.step(&CycleInputs { radar: None, ..inputs }, &mut Coast);
//! assert_eq!(out.mode, Mode::Fallback);
//! assert_eq!(out.command_milli, -450); // -200 - 2.5 m/s³ · 0.1 s
//! ```

use serde::{Deserialize, Serialize};

use crate::e2e::E2eConfig;
use crate::envelope::{
    Envelope, EnvelopeConfig, GuardInputs, InterventionCounters, Interventions, MilliAccel, Mode,
};
use crate::plausibility::PlausibilityConfig;
use crate::policy::{CommandLag, InputDomain};

/// Controller configuration; `Default` gives the documented defaults.
///
/// ```
/// let c = headway_firmware::controller::ControllerConfig::default();
/// assert_eq!((c.recovery_cycles, c.fallback_decel_milli), (10, 2_000));
/// assert_eq!((c.no_target_gap_cm, c.speed_limit_cms), (20_000, 2_500));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ControllerConfig {
    /// Receive checks of the input messages (period, lateness, counter jump);
    /// default [`crate::e2e::RX_CHECKS`].
    pub e2e: E2eConfig,
    /// Plausibility checks of the inputs after E2E ([`crate::plausibility`]);
    /// a frame that breaks one is not used.
    pub plausibility: PlausibilityConfig,
    /// The safety envelope (its `cycle_ms` is the control period ΔT of docs/science.md §1).
    pub envelope: EnvelopeConfig,
    /// Consecutive cycles of fresh, valid inputs before Fallback returns to
    /// Active. Default 10 (1 s at 10 Hz): long enough that a flickering
    /// sensor does not toggle the mode every other cycle.
    pub recovery_cycles: u16,
    /// Deceleration of the minimal-risk manoeuvre, milli-m/s² (positive).
    /// Default 2 m/s²: a firm but ordinary stop, half the policy's a_min.
    /// Its jerk limit is `envelope.limits.fallback.jerk_max_milli`.
    pub fallback_decel_milli: u32,
    /// Gap of the virtual leader used when the radar sees no target, cm.
    /// Default 200 m: far beyond any following gap at 25 m/s, so the policy
    /// drives as on an empty road.
    pub no_target_gap_cm: u32,
    /// Speed of the virtual leader, cm/s: the speed limit v_lim = 25 m/s of
    /// docs/science.md §2.
    pub speed_limit_cms: u32,
    /// `EcuStatus` is sent every this many cycles. Default 10: 1 Hz, the
    /// message's `GenMsgCycleTime` of 1000 ms in `headway.dbc`; 0: never.
    pub status_period_cycles: u16,
    /// Enforce the policy's validated domain ([`domain_check`]). Default
    /// on; off (as `envelope.enabled`) only for experiments that measure
    /// the bare fixed-point policy, such as `headway export`'s closed loop.
    #[serde(default = "enforce_domain_default")]
    pub enforce_domain: bool,
}

fn enforce_domain_default() -> bool {
    true
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            e2e: E2eConfig::default(),
            plausibility: PlausibilityConfig::default(),
            envelope: EnvelopeConfig::default(),
            recovery_cycles: 10,
            fallback_decel_milli: 2_000,
            no_target_gap_cm: 20_000,
            speed_limit_cms: 2_500,
            status_period_cycles: 10,
            enforce_domain: true,
        }
    }
}

/// The `Faults` bit field of `AccelCommand` (16 bits): the envelope's
/// [`Interventions`] of this cycle in bits 0-3, then the controller's own.
///
/// ```
/// use headway_firmware::controller::Faults;
/// let f = Faults::from_bits(Faults::RADAR_LOST.bits() | Faults::EGO_LOST.bits());
/// assert!(f.contains(Faults::RADAR_LOST) && f.contains(Faults::EGO_LOST));
/// assert!(!f.contains(Faults::BLOB_INVALID));
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Faults(u16);

impl Faults {
    /// Nothing to report.
    ///
    /// ```
    /// assert_eq!(headway_firmware::controller::Faults::NONE.bits(), 0);
    /// ```
    pub const NONE: Self = Self(0);
    /// No fresh, valid `RadarTarget` this cycle (silent, stale, bad CRC or
    /// counter, or `TargetStatus = sensor_fault`).
    ///
    /// ```
    /// assert_eq!(headway_firmware::controller::Faults::RADAR_LOST.bits(), 1 << 4);
    /// ```
    pub const RADAR_LOST: Self = Self(0x0010);
    /// No fresh, valid `EgoMotion` this cycle.
    ///
    /// ```
    /// assert_eq!(headway_firmware::controller::Faults::EGO_LOST.bits(), 1 << 5);
    /// ```
    pub const EGO_LOST: Self = Self(0x0020);
    /// The policy's forward pass failed this cycle.
    ///
    /// ```
    /// assert_eq!(headway_firmware::controller::Faults::POLICY_ERROR.bits(), 1 << 6);
    /// ```
    pub const POLICY_ERROR: Self = Self(0x0040);
    /// The policy blob failed its checks (mode Fault).
    ///
    /// ```
    /// assert_eq!(headway_firmware::controller::Faults::BLOB_INVALID.bits(), 1 << 7);
    /// ```
    pub const BLOB_INVALID: Self = Self(0x0080);
    /// The configuration failed [`EnvelopeConfig::validate`] (mode Fault).
    ///
    /// ```
    /// assert_eq!(headway_firmware::controller::Faults::CONFIG_INVALID.bits(), 1 << 8);
    /// ```
    pub const CONFIG_INVALID: Self = Self(0x0100);
    /// `TimeGap` was outside the blob's validated time-gap range and was
    /// clamped into it this cycle ([`crate::policy::InputDomain::time_gap_s`]).
    ///
    /// ```
    /// assert_eq!(headway_firmware::controller::Faults::TIME_GAP_CLAMPED.bits(), 1 << 9);
    /// ```
    pub const TIME_GAP_CLAMPED: Self = Self(0x0200);
    /// A policy input was beyond the blob's validated domain this cycle: the
    /// policy was not run (no engagement; Fallback when engaged).
    ///
    /// ```
    /// assert_eq!(headway_firmware::controller::Faults::OUT_OF_DOMAIN.bits(), 1 << 10);
    /// ```
    pub const OUT_OF_DOMAIN: Self = Self(0x0400);

    /// Every defined bit with the name the `Faults` comment of `headway.dbc`
    /// gives it (`bit N NAME: ...`), in bit order: the envelope's
    /// [`Interventions`] of this cycle (bits 0-3), then the controller's own
    /// faults. Bits not listed are reserved and sent as 0. A test parses the
    /// DBC comment and checks it against this table.
    ///
    /// ```
    /// use headway_firmware::controller::Faults;
    /// let mut all = 0u16;
    /// for (i, (f, _)) in Faults::NAMED.iter().enumerate() {
    ///     assert_eq!(f.bits(), 1 << i); // one bit each, no gaps
    ///     all |= f.bits();
    /// }
    /// assert_eq!(all, 0x07ff);
    /// ```
    pub const NAMED: [(Self, &'static str); 11] = [
        (
            Self::from_interventions(Interventions::CLAMP_HIGH),
            "CLAMP_HIGH",
        ),
        (
            Self::from_interventions(Interventions::CLAMP_LOW),
            "CLAMP_LOW",
        ),
        (Self::from_interventions(Interventions::JERK), "JERK"),
        (
            Self::from_interventions(Interventions::TTC_GUARD),
            "TTC_GUARD",
        ),
        (Self::RADAR_LOST, "RADAR_LOST"),
        (Self::EGO_LOST, "EGO_LOST"),
        (Self::POLICY_ERROR, "POLICY_ERROR"),
        (Self::BLOB_INVALID, "BLOB_INVALID"),
        (Self::CONFIG_INVALID, "CONFIG_INVALID"),
        (Self::TIME_GAP_CLAMPED, "TIME_GAP_CLAMPED"),
        (Self::OUT_OF_DOMAIN, "OUT_OF_DOMAIN"),
    ];

    /// Faults from raw bits.
    ///
    /// ```
    /// assert_eq!(headway_firmware::controller::Faults::from_bits(0x80), headway_firmware::controller::Faults::BLOB_INVALID);
    /// ```
    pub const fn from_bits(bits: u16) -> Self {
        Self(bits)
    }

    /// The raw bits, as sent in `Faults`.
    ///
    /// ```
    /// assert_eq!(headway_firmware::controller::Faults::EGO_LOST.bits(), 0x20);
    /// ```
    pub const fn bits(self) -> u16 {
        self.0
    }

    /// The envelope's interventions as faults (bits 0-3).
    ///
    /// ```
    /// use headway_firmware::{controller::Faults, envelope::Interventions};
    /// assert_eq!(Faults::from_interventions(Interventions::JERK).bits(), 4);
    /// ```
    pub const fn from_interventions(i: Interventions) -> Self {
        Self(i.bits() as u16)
    }

    /// Every bit of `other` is set.
    ///
    /// ```
    /// use headway_firmware::controller::Faults;
    /// assert!(!Faults::NONE.contains(Faults::EGO_LOST));
    /// ```
    pub const fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// Set the bits of `other`.
    ///
    /// ```
    /// use headway_firmware::controller::Faults;
    /// let mut f = Faults::NONE;
    /// f.insert(Faults::POLICY_ERROR);
    /// assert_eq!(f.bits(), 0x40);
    /// ```
    pub fn insert(&mut self, other: Self) {
        self.0 |= other.0;
    }
}

/// A `RadarTarget` that passed its E2E checks, in its wire units.
///
/// ```
/// let r = headway_firmware::controller::RadarInput { gap_cm: None, rel_speed_cms: 0 };
/// assert!(r.gap_cm.is_none()); // no target
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RadarInput {
    /// `Gap` S in cm; `None`: no target (the reserved raw value / `no_target`).
    pub gap_cm: Option<u32>,
    /// `RelSpeed` Δv = v_leader − v in cm/s.
    pub rel_speed_cms: i32,
}

/// An `EgoMotion` that passed its E2E checks, in its wire units.
///
/// ```
/// let e = headway_firmware::controller::EgoInput { accel_milli: 0, speed_cms: 2_000, time_gap_ds: 15, engage: true };
/// assert_eq!(e.time_gap_ds, 15); // 1.5 s
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EgoInput {
    /// `EgoSpeed` v in cm/s.
    pub speed_cms: u32,
    /// `TimeGap` T in 0.1 s.
    pub time_gap_ds: u32,
    /// `Engage`: the driver asks for the controller.
    pub engage: bool,
    /// `EgoAccel`: the measured (last realised) acceleration, milli-m/s²;
    /// the envelope's jerk limiter starts from it when the controller
    /// engages.
    pub accel_milli: i32,
}

/// What one cycle sees: each input `Some` only if fresh and valid per its
/// E2E receiver.
///
/// ```
/// let none = headway_firmware::controller::CycleInputs { radar: None, ego: None };
/// assert!(none.radar.is_none());
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CycleInputs {
    /// The radar, if usable this cycle.
    pub radar: Option<RadarInput>,
    /// The ego motion, if usable this cycle.
    pub ego: Option<EgoInput>,
}

/// The policy's state `s = (v, Δv, S, T)` of docs/science.md §1, in the wire units
/// (cm/s, cm/s, cm, 0.1 s); a missing target is already the virtual leader.
///
/// ```
/// let s = headway_firmware::controller::PolicyState { v_cms: 2_000, dv_cms: -100, gap_cm: 3_000, t_ds: 15 };
/// assert_eq!(s.physical(), [20.0, -1.0, 30.0, 1.5]);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyState {
    /// Ego speed v, cm/s.
    pub v_cms: i32,
    /// Relative speed Δv = v_leader − v, cm/s.
    pub dv_cms: i32,
    /// Gap S, cm.
    pub gap_cm: i32,
    /// Desired time gap T, 0.1 s.
    pub t_ds: i32,
}

impl PolicyState {
    /// Index of the gap S in [`PolicyState::physical`].
    ///
    /// ```
    /// use headway_firmware::controller::PolicyState;
    /// let s = PolicyState { v_cms: 0, dv_cms: 0, gap_cm: 4_200, t_ds: 10 };
    /// assert_eq!(s.physical()[PolicyState::GAP_INPUT], 42.0);
    /// ```
    pub const GAP_INPUT: usize = 2;

    /// `(v, Δv, S, T)` in m/s, m/s, m, s. One IEEE-754 division per value
    /// (correctly rounded, so the same on every target).
    ///
    /// ```
    /// let s = headway_firmware::controller::PolicyState { v_cms: 1, dv_cms: 0, gap_cm: 0, t_ds: 10 };
    /// assert_eq!(s.physical()[3], 1.0);
    /// ```
    pub fn physical(&self) -> [f32; 4] {
        [
            self.v_cms as f32 / 100.0,
            self.dv_cms as f32 / 100.0,
            self.gap_cm as f32 / 100.0,
            self.t_ds as f32 / 10.0,
        ]
    }
}

/// Map the inputs to the policy state of docs/science.md §1: v from `EgoSpeed`, Δv from
/// `RelSpeed`, S from `Gap`, T from `TimeGap`; with no target, a virtual
/// leader `no_target_gap_cm` ahead at `speed_limit_cms` (Δv = v_lim − v).
///
/// ```
/// use headway_firmware::controller::{policy_state, ControllerConfig, EgoInput, RadarInput};
/// let ego = EgoInput { accel_milli: 0, speed_cms: 1_000, time_gap_ds: 20, engage: true };
/// let s = policy_state(&ControllerConfig::default(), &RadarInput { gap_cm: None, rel_speed_cms: 0 }, &ego);
/// assert_eq!((s.gap_cm, s.dv_cms), (20_000, 1_500));
/// ```
pub fn policy_state(config: &ControllerConfig, radar: &RadarInput, ego: &EgoInput) -> PolicyState {
    let v = i32::try_from(ego.speed_cms).unwrap_or(i32::MAX);
    let (gap_cm, dv_cms) = match radar.gap_cm {
        Some(gap) => (gap, radar.rel_speed_cms),
        None => {
            let v_lim = i32::try_from(config.speed_limit_cms).unwrap_or(i32::MAX);
            (config.no_target_gap_cm, v_lim.saturating_sub(v))
        }
    };
    PolicyState {
        v_cms: v,
        dv_cms,
        gap_cm: i32::try_from(gap_cm).unwrap_or(i32::MAX),
        t_ds: i32::try_from(ego.time_gap_ds).unwrap_or(i32::MAX),
    }
}

/// Anything that maps a state to an acceleration command; the controller
/// uses the blob's fixed-point MLP, tests and experiments may plug in others.
///
/// ```
/// use headway_firmware::controller::{AccelPolicy, PolicyState};
/// struct Idm;
/// impl AccelPolicy for Idm {
///     fn accel_milli(&mut self, s: &PolicyState) -> Option<i32> { Some(s.dv_cms) }
/// }
/// let s = PolicyState { v_cms: 0, dv_cms: 42, gap_cm: 0, t_ds: 0 };
/// assert_eq!(Idm.accel_milli(&s), Some(42));
/// ```
pub trait AccelPolicy {
    /// The command for `state` in milli-m/s², or `None` if inference failed.
    fn accel_milli(&mut self, state: &PolicyState) -> Option<MilliAccel>;

    /// The domain the policy was validated on, which the [`Supervisor`]
    /// enforces ([`domain_check`]); `None` (the default): every state.
    fn domain(&self) -> Option<&InputDomain> {
        None
    }

    /// The lag between the policy and the envelope, which the
    /// [`Supervisor`] applies (`docs/science.md` §9.11); `None` (the
    /// default): the policy's command goes to the envelope as it is.
    fn command_lag(&self) -> Option<&CommandLag> {
        None
    }
}

/// What [`domain_check`] made of a state.
///
/// ```
/// use headway_firmware::controller::{domain_check, PolicyState};
/// let s = PolicyState { v_cms: 2_000, dv_cms: 0, gap_cm: 3_000, t_ds: 15 };
/// let v = domain_check(None, s);
/// assert_eq!((v.state, v.time_gap_clamped, v.outside), (s, false, None));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DomainVerdict {
    /// The state the policy gets: `TimeGap` clamped into the domain's range.
    pub state: PolicyState,
    /// `TimeGap` was outside the range (and clamped).
    pub time_gap_clamped: bool,
    /// The first input (index into [`PolicyState::physical`]) beyond its
    /// range, after the clamp; `None`: the state is inside the domain.
    pub outside: Option<usize>,
}

/// The domain rules of a state (`domain` `None`: any state is inside):
/// 1. `TimeGap` outside the domain's time-gap range is clamped to the
///    nearest raw value inside it (the driver's request is limited to what
///    the policy was trained for);
/// 2. a gap beyond the domain's largest gap is taken as that largest gap
///    (a far target, as the no-target virtual leader is: the policy sees
///    the leader nearer than it is, which only makes it more cautious; the
///    relative speed stays as measured);
/// 3. a state with any input beyond its range is outside: the policy is
///    not run on it (no extrapolation).
///
/// ```
/// use headway_firmware::controller::{domain_check, PolicyState};
/// use headway_firmware::policy::{InputDomain, InputRange};
/// let mut d = InputDomain::unbounded(4);
/// d.time_gap_s = InputRange { min: 1.0, max: 2.0 };
/// d.inputs[0] = InputRange { min: 0.0, max: 30.0 };
/// d.inputs[2] = InputRange { min: 0.5, max: 200.0 };
/// let s = PolicyState { v_cms: 2_000, dv_cms: 0, gap_cm: 3_000, t_ds: 50 };
/// let v = domain_check(Some(&d), s);
/// assert_eq!((v.state.t_ds, v.time_gap_clamped, v.outside), (20, true, None));
/// let v = domain_check(Some(&d), PolicyState { gap_cm: 30_000, ..s });
/// assert_eq!((v.state.gap_cm, v.outside), (20_000, None)); // a far target: 200 m
/// let v = domain_check(Some(&d), PolicyState { gap_cm: 30, ..s });
/// assert_eq!(v.outside, Some(2)); // 0.3 m: nearer than the validated gaps
/// let v = domain_check(Some(&d), PolicyState { v_cms: 3_500, ..s });
/// assert_eq!(v.outside, Some(0)); // 35 m/s: faster than validated
/// ```
pub fn domain_check(domain: Option<&InputDomain>, state: PolicyState) -> DomainVerdict {
    let Some(d) = domain else {
        return DomainVerdict {
            state,
            time_gap_clamped: false,
            outside: None,
        };
    };
    let mut state = state;
    let mut time_gap_clamped = false;
    // A loaded blob always has limits (the loader checks); without them no
    // time gap is inside.
    match d.time_gap_limits_ds() {
        Some((lo, hi)) => {
            let (lo, hi) = (
                i32::try_from(lo).unwrap_or(i32::MAX),
                i32::try_from(hi).unwrap_or(i32::MAX),
            );
            let t = state.t_ds.clamp(lo, hi.max(lo));
            time_gap_clamped = t != state.t_ds;
            state.t_ds = t;
        }
        None => {
            return DomainVerdict {
                state,
                time_gap_clamped,
                outside: Some(3),
            }
        }
    }
    if let Some(far) = d.inputs.get(PolicyState::GAP_INPUT) {
        state.gap_cm = state.gap_cm.min(largest_cm_within(far.max));
    }
    DomainVerdict {
        state,
        time_gap_clamped,
        outside: d.first_outside(&state.physical()),
    }
}

/// The largest `cm` whose `cm as f32 / 100.0` is at most `max_m` (0 for a
/// negative or NaN `max_m`, `i32::MAX` for a huge one).
fn largest_cm_within(max_m: f32) -> i32 {
    if !(max_m >= 0.0) {
        return 0;
    }
    // A saturating cast, corrected by a step or two (bounded: beyond 2^24
    // cm the f32 grid is coarser than 1 cm and a few cm do not matter).
    let mut cm = (max_m * 100.0) as i32;
    for _ in 0..4 {
        if cm > 0 && cm as f32 / 100.0 > max_m {
            cm -= 1;
        }
    }
    for _ in 0..4 {
        if cm < i32::MAX && (cm + 1) as f32 / 100.0 <= max_m {
            cm += 1;
        }
    }
    cm
}

/// What one cycle decided.
///
/// ```
/// use headway_firmware::controller::{ControllerConfig, CycleInputs, PolicyState, Supervisor};
/// let mut sup = Supervisor::new(ControllerConfig::default(), false);
/// let out = sup.step(&CycleInputs { radar: None, ego: None }, &mut |_: &PolicyState| Some(0));
/// assert_eq!(out.mode, headway_firmware::envelope::Mode::Fault);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CycleOutput {
    /// Mode this cycle (sent as `Mode`).
    pub mode: Mode,
    /// Command after the envelope, milli-m/s² (sent as `AccelCmd`).
    pub command_milli: MilliAccel,
    /// Fault and intervention bits (sent as `Faults`).
    pub faults: Faults,
    /// The raw command before the envelope (the policy's after the command
    /// lag, or the fallback target).
    pub raw_milli: MilliAccel,
}

impl<F: FnMut(&PolicyState) -> Option<MilliAccel>> AccelPolicy for F {
    fn accel_milli(&mut self, state: &PolicyState) -> Option<MilliAccel> {
        self(state)
    }
}

/// The mode state machine plus the envelope.
///
/// ```
/// use headway_firmware::controller::{ControllerConfig, Supervisor};
/// let sup = Supervisor::new(ControllerConfig::default(), true);
/// assert_eq!(sup.mode(), headway_firmware::envelope::Mode::Standby);
/// ```
#[derive(Clone, Debug)]
pub struct Supervisor {
    config: ControllerConfig,
    mode: Mode,
    envelope: Envelope,
    good_cycles: u16,
    static_faults: Faults,
}

impl Supervisor {
    /// A supervisor in Standby, or in Fault when `policy_ok` is false or the
    /// configuration fails [`EnvelopeConfig::validate`].
    ///
    /// ```
    /// use headway_firmware::controller::{ControllerConfig, Faults, Supervisor};
    /// let sup = Supervisor::new(ControllerConfig::default(), false);
    /// assert_eq!(sup.mode(), headway_firmware::envelope::Mode::Fault);
    /// ```
    pub fn new(config: ControllerConfig, policy_ok: bool) -> Self {
        let mut static_faults = Faults::NONE;
        if !policy_ok {
            static_faults.insert(Faults::BLOB_INVALID);
        }
        if config.envelope.validate().is_err() {
            static_faults.insert(Faults::CONFIG_INVALID);
        }
        let mode = if static_faults == Faults::NONE {
            Mode::Standby
        } else {
            Mode::Fault
        };
        Self {
            config,
            mode,
            envelope: Envelope::new(config.envelope),
            good_cycles: 0,
            static_faults,
        }
    }

    /// The current mode.
    ///
    /// ```
    /// let sup = headway_firmware::controller::Supervisor::new(Default::default(), true);
    /// assert_eq!(sup.mode(), headway_firmware::envelope::Mode::Standby);
    /// ```
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The configuration.
    ///
    /// ```
    /// let sup = headway_firmware::controller::Supervisor::new(Default::default(), true);
    /// assert_eq!(sup.config().recovery_cycles, 10);
    /// ```
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The envelope's intervention counters so far.
    ///
    /// ```
    /// let sup = headway_firmware::controller::Supervisor::new(Default::default(), true);
    /// assert_eq!(sup.interventions().total(), 0);
    /// ```
    pub fn interventions(&self) -> &InterventionCounters {
        self.envelope.counters()
    }

    /// One 100 ms cycle: update the mode from `inputs`, compute the raw
    /// command (the policy's after its command lag in Active, the fallback
    /// target in Fallback, 0 otherwise) and pass it through the envelope. A policy that fails
    /// while engaged sends the controller to Fallback; one that fails on the
    /// cycle that would engage keeps it in Standby.
    ///
    /// ```
    /// use headway_firmware::controller::{ControllerConfig, CycleInputs, EgoInput, PolicyState, RadarInput, Supervisor};
    /// use headway_firmware::envelope::Mode;
    /// let mut sup = Supervisor::new(ControllerConfig::default(), true);
    /// let ego = EgoInput { accel_milli: 0, speed_cms: 0, time_gap_ds: 15, engage: false };
    /// let inputs = CycleInputs { radar: None, ego: Some(ego) };
    /// // Not engaged: standby and a zero command whatever the policy says.
    /// let out = sup.step(&inputs, &mut |_: &PolicyState| Some(1_000));
    /// assert_eq!((out.mode, out.command_milli), (Mode::Standby, 0));
    /// ```
    pub fn step(&mut self, inputs: &CycleInputs, policy: &mut impl AccelPolicy) -> CycleOutput {
        let mut faults = self.static_faults;
        if inputs.radar.is_none() {
            faults.insert(Faults::RADAR_LOST);
        }
        if inputs.ego.is_none() {
            faults.insert(Faults::EGO_LOST);
        }
        // The state and its domain verdict, when both inputs are usable.
        let state = match (inputs.radar, inputs.ego) {
            (Some(radar), Some(ego)) => {
                let domain = if self.config.enforce_domain {
                    policy.domain()
                } else {
                    None
                };
                let v = domain_check(domain, policy_state(&self.config, &radar, &ego));
                if v.time_gap_clamped {
                    faults.insert(Faults::TIME_GAP_CLAMPED);
                }
                if v.outside.is_some() {
                    faults.insert(Faults::OUT_OF_DOMAIN);
                }
                Some(v)
            }
            _ => None,
        };
        let in_domain = state.is_some_and(|v| v.outside.is_none());
        let engaging = self.mode == Mode::Standby;
        self.mode = self.next_mode(inputs, in_domain);

        if engaging && self.mode == Mode::Active {
            // Bumpless engagement: the jerk limit and the command lag count
            // from the measured acceleration, not from the 0 of Standby
            // (after an ECU reset the vehicle may be braking already).
            if let Some(ego) = inputs.ego {
                self.envelope.seed_last_command(self.mode, ego.accel_milli);
            }
        }
        let mut raw = 0;
        if self.mode == Mode::Active {
            match state {
                Some(v) => match policy.accel_milli(&v.state) {
                    Some(a) => {
                        // The lag starts from the command last sent, so a
                        // TTC guard or a Fallback is ramped out of, not
                        // forgotten.
                        let previous = self.envelope.last_command_milli();
                        raw = policy
                            .command_lag()
                            .map_or(a, |lag| lag.apply(previous, a, v.state.t_ds));
                    }
                    None => {
                        faults.insert(Faults::POLICY_ERROR);
                        if engaging {
                            // Never engage on a failing policy.
                            self.mode = Mode::Standby;
                        } else {
                            self.enter_fallback();
                        }
                    }
                },
                // next_mode only enters Active with both inputs.
                None => self.enter_fallback(),
            }
        }
        if self.mode == Mode::Fallback {
            raw = 0i32.saturating_sub_unsigned(self.config.fallback_decel_milli);
        }

        let guard = inputs.radar.and_then(|r| {
            r.gap_cm.map(|gap| GuardInputs {
                gap_cm: i32::try_from(gap).unwrap_or(i32::MAX),
                rel_speed_cms: r.rel_speed_cms,
            })
        });
        let decision = self.envelope.apply(self.mode, raw, guard);
        faults.insert(Faults::from_interventions(decision.interventions));
        CycleOutput {
            mode: self.mode,
            command_milli: decision.command_milli,
            faults,
            raw_milli: raw,
        }
    }

    fn enter_fallback(&mut self) {
        self.mode = Mode::Fallback;
        self.good_cycles = 0;
    }

    /// The transition of this cycle (`in_domain`: the state is inside the
    /// policy's validated domain, [`domain_check`]).
    fn next_mode(&mut self, inputs: &CycleInputs, in_domain: bool) -> Mode {
        let inputs_ok = inputs.radar.is_some() && inputs.ego.is_some() && in_domain;
        let engage = inputs.ego.map(|e| e.engage);
        match self.mode {
            Mode::Fault => Mode::Fault,
            Mode::Standby => {
                if inputs_ok && engage == Some(true) {
                    Mode::Active
                } else {
                    Mode::Standby
                }
            }
            Mode::Active | Mode::Fallback if engage == Some(false) => Mode::Standby,
            Mode::Active => {
                if inputs_ok {
                    Mode::Active
                } else {
                    self.good_cycles = 0;
                    Mode::Fallback
                }
            }
            Mode::Fallback => {
                if inputs_ok {
                    self.good_cycles = self.good_cycles.saturating_add(1);
                } else {
                    self.good_cycles = 0;
                }
                if self.good_cycles >= self.config.recovery_cycles {
                    Mode::Active
                } else {
                    Mode::Fallback
                }
            }
        }
    }
}
