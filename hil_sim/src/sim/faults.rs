//! Fault injection between the simulator's transmitters and the bus: what
//! happens to `RadarTarget` / `EgoMotion` frames on their way to the ECU,
//! plus an ECU reset and a rogue node flooding the bus.
//!
//! Every random draw comes from a `ChaCha8Rng` seeded by [`FaultSpec::seed`].
//!
//! ```
//! use hil_sim::sim::faults::{FaultKind, FaultSpec, Injector, Target};
//! use firmware::wire::{Message, RadarTargetRepr, TargetStatus, Frame, MessageKind};
//! let spec = FaultSpec { name: "crc".into(), target: Target::Radar, kind: FaultKind::CrcCorrupt,
//!     start_step: 1, duration_steps: 1, seed: 0 };
//! let mut inj = Injector::new(&spec);
//! let f = Message::RadarTarget(RadarTargetRepr { gap: Some(9.0), rel_speed: 0.0, status: TargetStatus::Tracked }).emit(0);
//! assert_eq!(inj.apply(0, vec![f]), vec![f]); // before the window: untouched
//! let bad = inj.apply(1, vec![f]);
//! assert!(!Frame::new_unchecked(bad[0].data()).verify_crc(MessageKind::RadarTarget.data_id()));
//! ```

use firmware::wire::signals::{ego_motion, radar_target};
use firmware::wire::{CanFrame, Frame, MessageKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Which input message a fault hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// `RadarTarget`.
    Radar,
    /// `EgoMotion`.
    Ego,
    /// Both.
    Both,
}

impl Target {
    /// Whether a frame of `kind` is hit.
    pub fn hits(self, kind: Option<MessageKind>) -> bool {
        matches!(
            (self, kind),
            (Target::Radar | Target::Both, Some(MessageKind::RadarTarget))
                | (Target::Ego | Target::Both, Some(MessageKind::EgoMotion))
        )
    }
}

/// What a fault does, inside its window.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FaultKind {
    /// No fault (the baseline).
    None,
    /// Each frame is lost with probability `rate`.
    Drop {
        /// Loss probability per frame, 0..=1.
        rate: f64,
    },
    /// Each frame is held back `cycles` cycles.
    Delay {
        /// Delay in cycles.
        cycles: usize,
    },
    /// Each frame is sent twice.
    Duplicate,
    /// The CRC byte is inverted.
    CrcCorrupt,
    /// The alive counter stays at its value at the window start (CRC valid).
    CounterFreeze,
    /// The alive counter jumps ahead by `by` at the window start and back at its end (CRC valid).
    CounterJump {
        /// Counter offset, mod 16.
        by: u8,
    },
    /// The signals stay at their values at the window start; counter and CRC stay valid (a stuck sensor).
    Stuck,
    /// A signal outside what the DBC allows: `TargetStatus` raw 9 (its value
    /// table is 0..3) for `RadarTarget`, `EgoSpeed` at its raw maximum
    /// (655.35 m/s) for `EgoMotion`; CRC valid.
    OutOfRange,
    /// No frame at all.
    Silence,
    /// The ECU reboots at the window start.
    EcuReset,
    /// A rogue node sends `frames_per_cycle` frames of `id` (higher priority
    /// than every headway message) each cycle of the window.
    Flood {
        /// Rogue identifier.
        id: u16,
        /// Frames per cycle.
        frames_per_cycle: usize,
    },
}

/// One fault of the matrix: what, on which message, when.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FaultSpec {
    /// Name in `faults.json`.
    pub name: String,
    /// Message hit.
    pub target: Target,
    /// What happens.
    pub kind: FaultKind,
    /// First step (of each event) in the window.
    pub start_step: usize,
    /// Steps in the window.
    pub duration_steps: usize,
    /// Seed of the random draws.
    pub seed: u64,
}

impl FaultSpec {
    /// The fault-free baseline.
    pub fn none() -> Self {
        Self {
            name: "none".into(),
            target: Target::Both,
            kind: FaultKind::None,
            start_step: 0,
            duration_steps: 0,
            seed: 0,
        }
    }

    /// Whether `step` is inside the window.
    pub fn active(&self, step: usize) -> bool {
        step >= self.start_step && step < self.start_step.saturating_add(self.duration_steps)
    }
}

/// The injector's state over one event.
#[derive(Debug, Clone)]
pub struct Injector {
    spec: FaultSpec,
    rng: ChaCha8Rng,
    delayed: Vec<(usize, CanFrame)>,
    frozen_counter: [Option<u8>; 2],
    stuck: [Option<[u8; 8]>; 2],
}

fn slot(kind: Option<MessageKind>) -> usize {
    usize::from(kind == Some(MessageKind::EgoMotion))
}

fn reseal(frame: &CanFrame, kind: MessageKind, edit: impl FnOnce(&mut Frame<[u8; 8]>)) -> CanFrame {
    let mut data = [0u8; 8];
    let n = frame.data().len().min(8);
    data[..n].copy_from_slice(&frame.data()[..n]);
    let mut view = Frame::new_unchecked(data);
    edit(&mut view);
    view.fill_crc(kind.data_id());
    CanFrame::try_new(frame.raw_id(), &view.into_inner()[..n]).unwrap_or(*frame)
}

impl Injector {
    /// A fresh injector for one event.
    pub fn new(spec: &FaultSpec) -> Self {
        Self {
            spec: spec.clone(),
            rng: ChaCha8Rng::seed_from_u64(spec.seed),
            delayed: Vec::new(),
            frozen_counter: [None; 2],
            stuck: [None; 2],
        }
    }

    /// The spec.
    pub fn spec(&self) -> &FaultSpec {
        &self.spec
    }

    /// Whether the ECU is to be reset before the inputs of `step`.
    pub fn reset_before(&self, step: usize) -> bool {
        matches!(self.spec.kind, FaultKind::EcuReset) && step == self.spec.start_step
    }

    /// The rogue frames to send before the inputs of `step`.
    pub fn flood(&self, step: usize) -> Option<(u16, usize)> {
        match self.spec.kind {
            FaultKind::Flood {
                id,
                frames_per_cycle,
            } if self.spec.active(step) => Some((id, frames_per_cycle)),
            _ => None,
        }
    }

    /// The frames that go on the bus at `step` for the simulator's `frames`
    /// of that step (held-back frames first).
    pub fn apply(&mut self, step: usize, frames: Vec<CanFrame>) -> Vec<CanFrame> {
        let mut out: Vec<CanFrame> = Vec::new();
        let (due, later): (Vec<_>, Vec<_>) =
            self.delayed.drain(..).partition(|(at, _)| *at <= step);
        self.delayed = later;
        out.extend(due.into_iter().map(|(_, f)| f));
        let active = self.spec.active(step);
        for f in frames {
            let kind = MessageKind::from_id(f.raw_id());
            if !active || !self.spec.target.hits(kind) {
                out.push(f);
                continue;
            }
            let Some(k) = kind else { continue };
            let view = Frame::new_unchecked(f.data());
            let s = slot(kind);
            match &self.spec.kind {
                FaultKind::None | FaultKind::EcuReset | FaultKind::Flood { .. } => out.push(f),
                FaultKind::Drop { rate } => {
                    if self.rng.random::<f64>() >= *rate {
                        out.push(f);
                    }
                }
                FaultKind::Delay { cycles } => self.delayed.push((step + cycles, f)),
                FaultKind::Duplicate => {
                    out.push(f);
                    out.push(f);
                }
                FaultKind::CrcCorrupt => {
                    let mut data = [0u8; 8];
                    let n = f.data().len().min(8);
                    data[..n].copy_from_slice(&f.data()[..n]);
                    if let Some(b) = data.get_mut(7) {
                        *b = !*b;
                    }
                    out.push(CanFrame::try_new(f.raw_id(), &data[..n]).unwrap_or(f));
                }
                FaultKind::CounterFreeze => {
                    let c = *self.frozen_counter[s].get_or_insert(view.counter());
                    out.push(reseal(&f, k, |v| v.set_counter(c)));
                }
                FaultKind::CounterJump { by } => {
                    let c = view.counter().wrapping_add(*by) & 0x0f;
                    out.push(reseal(&f, k, |v| v.set_counter(c)));
                }
                FaultKind::Stuck => {
                    let mut now = [0u8; 8];
                    let n = f.data().len().min(8);
                    now[..n].copy_from_slice(&f.data()[..n]);
                    let held = *self.stuck[s].get_or_insert(now);
                    let counter = view.counter();
                    out.push(reseal(&f, k, |v| {
                        v.as_bytes_mut()[..7].copy_from_slice(&held[..7]);
                        v.set_counter(counter);
                    }));
                }
                FaultKind::OutOfRange => out.push(reseal(&f, k, |v| match k {
                    MessageKind::RadarTarget => v.set(&radar_target::TARGET_STATUS, 9),
                    _ => v.set(&ego_motion::EGO_SPEED, 0xffff),
                })),
                FaultKind::Silence => {}
            }
        }
        out
    }
}
