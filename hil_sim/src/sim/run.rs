//! The loop itself: the simulator on a [`CanBus`], one cycle per control
//! period, in lockstep (wait for each command, so the run is deterministic
//! and as fast as the ECU answers) or in realtime (a 10 Hz wall clock;
//! latency and deadline misses measured).
//!
//! Per event: [`LoopConfig::settle_cycles`] disengaged cycles (the driver
//! has not engaged yet: the ECU goes to Standby, whatever the previous event
//! left), then one cycle per step of the event: send the step's
//! `RadarTarget` and `EgoMotion` (through the fault [`Injector`]), wait for
//! the `AccelCommand` answering them, apply it (`docs/science.md` §1), next step. A gap
//! at or below 0 is a collision and ends the event.

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use headway_firmware::wire::signals::{accel_command, ego_motion, radar_target};
use headway_firmware::wire::{CanFrame, Frame, Message, MessageKind, Signal};
use headway_io::events::Event;

use super::faults::{FaultSpec, Injector};
use headway_sim::models::firmware::{accel_command, alive_counter};

use super::plant::{Plant, PlantConfig};
use crate::bus::CanBus;
use crate::ecu::on_bus::Announce;

/// Lockstep or realtime.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum LoopMode {
    /// Time advances when the cycle's command has arrived.
    #[default]
    Lockstep,
    /// A 10 Hz wall clock.
    Realtime,
}

/// The loop's configuration; `Default` is a 100 ms lockstep loop.
///
/// ```
/// let c = headway_hil::sim::run::LoopConfig::default();
/// assert_eq!((c.cycle_ms, c.settle_cycles, c.command_timeout_ms), (100, 2, 3000));
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    /// Lockstep or realtime.
    pub mode: LoopMode,
    /// Vehicle and driver.
    pub plant: PlantConfig,
    /// Control period ΔT, ms (`docs/science.md` §1: 0.1 s; the events' time step).
    pub cycle_ms: u64,
    /// Disengaged cycles before each event.
    pub settle_cycles: usize,
    /// Lockstep: longest wait for a cycle's command before the run fails, ms.
    pub command_timeout_ms: u64,
    /// Wait for one command before the first inputs: for an ECU that runs
    /// on its own timer (QEMU), so inputs go out right after its cycle.
    pub sync_first: bool,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            mode: LoopMode::Lockstep,
            plant: PlantConfig::default(),
            cycle_ms: 100,
            settle_cycles: 2,
            command_timeout_ms: 3000,
            sync_first: false,
        }
    }
}

/// What happened in one cycle, as the replay needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleRecord {
    /// Index of the event (`None`: never), its step; settle cycles have `step: None`.
    pub event: usize,
    /// Step of the event, `None` for a settle cycle.
    pub step: Option<usize>,
    /// The ECU was reset before this cycle's frames.
    pub reset_before: bool,
    /// Frames sent to the ECU this cycle, in order.
    pub sent: Vec<CanFrame>,
    /// The `AccelCommand` answering them (`None`: none before the deadline).
    pub command: Option<CanFrame>,
    /// Wall time from the last input frame sent to the command, ms.
    pub latency_ms: Option<f64>,
}

/// One row per event step (`hil.json` `steps`, `steps.csv`). Plant values
/// are the simulator's truth before the step; `sent_*` and the command are
/// the signal values on the wire (raw / resolution, as cantools decodes
/// them); a `None` is a frame that was not sent (faults) or did not come.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepRow {
    /// Event id.
    pub event: String,
    /// Step within the event.
    pub step: usize,
    /// Time within the event, s.
    pub t_s: f64,
    /// Gap S, m.
    pub gap_m: f64,
    /// Ego speed v, m/s.
    pub speed_mps: f64,
    /// Leader speed, m/s.
    pub leader_speed_mps: f64,
    /// `RadarTarget.Gap` sent, m (`None` also for raw 65535 = no target).
    pub sent_gap_m: Option<f64>,
    /// `RadarTarget.RelSpeed` sent, m/s.
    pub sent_rel_speed_mps: Option<f64>,
    /// `EgoMotion.EgoSpeed` sent, m/s.
    pub sent_ego_speed_mps: Option<f64>,
    /// `EgoMotion.EgoAccel` sent, m/s².
    pub sent_ego_accel_mps2: Option<f64>,
    /// `EgoMotion.TimeGap` sent, s.
    pub sent_time_gap_s: Option<f64>,
    /// `AccelCommand.AccelCmd`, m/s².
    pub accel_cmd_mps2: Option<f64>,
    /// `AccelCommand.Mode` (raw: 0 standby, 1 active, 2 fallback, 3 fault).
    pub mode: Option<u8>,
    /// `AccelCommand.Faults`.
    pub faults: Option<u16>,
    /// `AccelCommand.Counter`.
    pub command_counter: Option<u8>,
    /// Acceleration the actuator applied, m/s².
    pub applied_accel_mps2: f64,
}

/// Everything a run produced.
#[derive(Debug, Clone, Default)]
pub struct LoopOutput {
    /// The command the loop synchronised on ([`LoopConfig::sync_first`]).
    pub sync: Option<CanFrame>,
    /// Every cycle.
    pub cycles: Vec<CycleRecord>,
    /// Every event step.
    pub rows: Vec<StepRow>,
    /// Per event: steps driven and whether it ended in a collision.
    pub events: Vec<(String, usize, bool)>,
    /// `EcuStatus.RxErrors` of the last status frame seen.
    pub last_rx_errors: Option<u8>,
    /// `EcuStatus` frames seen.
    pub status_frames: usize,
}

/// Physical value of `sig` in `frame`: raw / counts per unit + offset, in f64.
pub fn physical(frame: &CanFrame, sig: &Signal) -> f64 {
    let raw = Frame::new_unchecked(frame.data()).get(sig);
    raw as f64 / f64::from(sig.counts_per_unit.max(1)) + f64::from(sig.offset)
}

/// Hooks into the ECU and the bus beside the simulator.
#[derive(Default)]
pub struct Hooks<'a> {
    /// Announce each cycle to an in-process lockstep ECU (its input frame
    /// count and whether to reset it first); `None` for other ECUs, which
    /// then cannot be reset.
    pub announce: Option<&'a dyn Fn(Announce)>,
    /// Reset an ECU that is not announced (the QEMU ECU: restart its
    /// process), called before the frames of the cycle it resets.
    pub reset: Option<&'a mut dyn FnMut() -> Result<()>>,
    /// The rogue node's bus handle (a fault).
    pub rogue: Option<&'a mut dyn CanBus>,
    /// Called after each event with (events done, total).
    pub progress: Option<&'a dyn Fn(usize, usize)>,
}

struct Waiter<'o> {
    out: &'o mut LoopOutput,
}

impl Waiter<'_> {
    /// Frames until an `AccelCommand` or `deadline`; status frames noted.
    fn command(
        &mut self,
        bus: &mut dyn CanBus,
        deadline: Instant,
    ) -> Result<Option<(CanFrame, Instant)>> {
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let Some(f) = bus.recv(left)? else {
                if Instant::now() >= deadline {
                    return Ok(None);
                }
                continue;
            };
            match MessageKind::from_id(f.raw_id()) {
                Some(MessageKind::AccelCommand) => return Ok(Some((f, Instant::now()))),
                Some(MessageKind::EcuStatus) => {
                    if let Ok(Message::EcuStatus(s)) = Message::parse(&f) {
                        self.out.last_rx_errors = Some(s.rx_errors);
                        self.out.status_frames += 1;
                    }
                }
                _ => {}
            }
        }
    }
}

fn last_of(sent: &[CanFrame], kind: MessageKind) -> Option<&CanFrame> {
    sent.iter().rev().find(|f| f.raw_id() == kind.id())
}

/// Drive `events` through the ECU on `bus` with `fault` injected.
pub fn run_loop(
    bus: &mut dyn CanBus,
    events: &[Event],
    cfg: &LoopConfig,
    fault: &FaultSpec,
    mut hooks: Hooks<'_>,
) -> Result<LoopOutput> {
    let mut out = LoopOutput::default();
    let period = Duration::from_millis(cfg.cycle_ms.max(1));
    let timeout = Duration::from_millis(cfg.command_timeout_ms.max(1));
    if cfg.sync_first {
        // Drop what is queued, then take the next command as the phase.
        while bus.recv(Duration::ZERO)?.is_some() {}
        let got = Waiter { out: &mut out }.command(bus, Instant::now() + timeout)?;
        out.sync = Some(
            got.context("no AccelCommand from the ECU to synchronise on")?
                .0,
        );
    }
    let t0 = Instant::now();
    let mut tick = 0u64;
    for (ei, event) in events.iter().enumerate() {
        let mut plant = Plant::new(event, cfg.plant);
        let mut injector = Injector::new(fault);
        let mut last_applied = cfg.plant.initial_accel_mps2;
        let mut settle = cfg.settle_cycles;
        loop {
            let step = if settle > 0 {
                None
            } else if plant.running() {
                Some(plant.step)
            } else {
                break;
            };
            let engage = step.is_some();
            let mut reset_before = false;
            // Both inputs carry the cycle's alive counter (cycles of the
            // whole run: the ECU's receivers see one unbroken sequence).
            let mut sent = plant.inputs(engage).frames(alive_counter(tick)).to_vec();
            if let Some(k) = step {
                reset_before = injector.reset_before(k);
                if reset_before && hooks.announce.is_none() {
                    match hooks.reset.as_deref_mut() {
                        Some(reset) => reset()
                            .with_context(|| format!("fault `{}`: reset the ECU", fault.name))?,
                        None => bail!("fault `{}`: this ECU runner cannot be reset", fault.name),
                    }
                }
                if let (Some((id, n)), Some(rogue)) =
                    (injector.flood(k), hooks.rogue.as_deref_mut())
                {
                    let junk = CanFrame::try_new(id, &[0xff; 8])
                        .map_err(|e| anyhow::anyhow!("flood id: {e:?}"))?;
                    for _ in 0..n {
                        rogue.send(&junk)?;
                    }
                }
                sent = injector.apply(k, sent);
            }
            if cfg.mode == LoopMode::Realtime {
                let at = t0 + period * u32::try_from(tick).unwrap_or(u32::MAX);
                if let Some(d) = at.checked_duration_since(Instant::now()) {
                    std::thread::sleep(d);
                }
                // A command that came after its deadline answers an old
                // cycle: drop it so it is not taken for this one's.
                while bus.recv(Duration::ZERO)?.is_some() {}
            }
            if let Some(announce) = hooks.announce {
                let inputs = sent
                    .iter()
                    .filter(|f| {
                        matches!(
                            MessageKind::from_id(f.raw_id()),
                            Some(MessageKind::RadarTarget | MessageKind::EgoMotion)
                        )
                    })
                    .count();
                announce(Announce {
                    reset: reset_before,
                    inputs,
                });
            }
            for f in &sent {
                bus.send(f)?;
            }
            let sent_at = Instant::now();
            let deadline = match cfg.mode {
                LoopMode::Lockstep => sent_at + timeout,
                LoopMode::Realtime => t0 + period * u32::try_from(tick + 1).unwrap_or(u32::MAX),
            };
            let got = Waiter { out: &mut out }.command(bus, deadline)?;
            if got.is_none() && cfg.mode == LoopMode::Lockstep {
                bail!(
                    "event {} step {step:?}: no AccelCommand within {timeout:?} (is the ECU on the bus?)",
                    event.id
                );
            }
            tick += 1;
            let command = got.map(|(f, _)| f);
            let latency_ms = got.map(|(_, at)| at.duration_since(sent_at).as_secs_f64() * 1e3);
            let parsed = command.as_ref().and_then(accel_command);
            // The actuator holds the last command when none came in time.
            let applied = match (parsed, command.as_ref()) {
                (Some(c), Some(f)) => {
                    plant.actuated(physical(f, &accel_command::ACCEL_CMD), c.mode)
                }
                _ => last_applied,
            };
            out.cycles.push(CycleRecord {
                event: ei,
                step,
                reset_before,
                sent: sent.clone(),
                command,
                latency_ms,
            });
            match step {
                None => settle -= 1,
                Some(k) => {
                    let radar = last_of(&sent, MessageKind::RadarTarget);
                    let ego = last_of(&sent, MessageKind::EgoMotion);
                    let gap = radar.and_then(|f| {
                        (Frame::new_unchecked(f.data()).get(&radar_target::GAP)
                            != radar_target::GAP_NO_TARGET)
                            .then(|| physical(f, &radar_target::GAP))
                    });
                    out.rows.push(StepRow {
                        event: event.id.clone(),
                        step: k,
                        t_s: k as f64 * event.dt,
                        gap_m: plant.gap_m,
                        speed_mps: plant.speed_mps,
                        leader_speed_mps: plant.leader_speed_mps(),
                        sent_gap_m: gap,
                        sent_rel_speed_mps: radar.map(|f| physical(f, &radar_target::REL_SPEED)),
                        sent_ego_speed_mps: ego.map(|f| physical(f, &ego_motion::EGO_SPEED)),
                        sent_ego_accel_mps2: ego.map(|f| physical(f, &ego_motion::EGO_ACCEL)),
                        sent_time_gap_s: ego.map(|f| physical(f, &ego_motion::TIME_GAP)),
                        accel_cmd_mps2: command
                            .as_ref()
                            .map(|f| physical(f, &accel_command::ACCEL_CMD)),
                        mode: parsed.map(|c| c.mode.raw() as u8),
                        faults: parsed.map(|c| c.faults),
                        command_counter: command
                            .as_ref()
                            .map(|f| Frame::new_unchecked(f.data()).counter()),
                        applied_accel_mps2: applied,
                    });
                    plant.advance(applied);
                    last_applied = applied;
                }
            }
        }
        out.events
            .push((event.id.clone(), plant.step, plant.collided));
        if let Some(p) = hooks.progress {
            p(ei + 1, events.len());
        }
    }
    Ok(out)
}
