//! The native ECU attached to a CAN bus (`hil-sim ecu --bus URL`): the
//! firmware's [`Controller`] fed the frames of any [`CanBus`], its cycle
//! output sent back on the bus. No SLCAN in between: on a bus the ECU is a
//! node like any other.
//!
//! Clocks ([`BusClock`]):
//! - [`BusClock::Lockstep`]: virtual time. A cycle runs as soon as one
//!   `RadarTarget` and one `EgoMotion` have arrived since the previous cycle,
//!   at the previous cycle's time plus one period; frames are stamped 1 ms
//!   after the previous cycle. No cycle runs before the first input frame
//!   (so the run does not depend on when the simulator connected); after
//!   that, when a cycle's inputs stay incomplete for
//!   [`OnBusConfig::lockstep_timeout_ms`] of wall time (a dropped frame), the
//!   cycle runs without them. The output depends only on the frames and
//!   their order, never on host load: an in-process replay uses the same
//!   times (`headway_sim::models::firmware::CycleSchedule::lockstep`). The schedule is
//!   [`headway_firmware::ecu_loop::LockstepClock`], the same code the lockstep build
//!   of the Cortex-M4F ECU (`headway-ecu-lockstep`) runs.
//!
//!   With [`OnBusConfig::announced`] (the in-process ECU of `hil-sim run`),
//!   the simulator announces each cycle instead ([`EcuControl::announce`]:
//!   how many input frames it is sending, and whether to reset first); the
//!   cycle runs once that many input frames have arrived, with no wall-clock
//!   timeout at all, so even runs with dropped, delayed or duplicated frames
//!   are exactly reproducible.
//! - [`BusClock::Triggered`]: as lockstep, but stamped with wall time since
//!   start (realtime runs: the cycle answers its inputs at once, and runs
//!   anyway [`OnBusConfig::triggered_timeout_ms`] after the previous one).
//! - [`BusClock::Timer`]: a free-running 10 Hz cycle on wall time, like the
//!   board.
//!
//! ```
//! use headway_hil::bus::{socketcand::{server::{BusServer, ServerConfig}, Client}, CanBus};
//! use headway_hil::ecu::on_bus::{spawn_on_bus, BusClock, OnBusConfig};
//! use headway_hil::ecu::native::Blob;
//! use std::time::Duration;
//! let server = BusServer::spawn("127.0.0.1:0", ServerConfig::default())?;
//! let url = format!("socketcand://{}/vcan0", server.addr());
//! let ecu = spawn_on_bus(&url, Blob::embedded(), OnBusConfig { clock: BusClock::Lockstep, ..Default::default() })?;
//! let mut sim = Client::connect(&server.addr().to_string(), "vcan0", Duration::from_secs(2))?;
//! server.wait_ready(2, Duration::from_secs(2))?;
//! # use headway_firmware::wire::{Message, RadarTargetRepr, EgoMotionRepr, TargetStatus};
//! sim.send(&Message::RadarTarget(RadarTargetRepr { gap: Some(30.0), rel_speed: 0.0, status: TargetStatus::Tracked }).emit(0))?;
//! sim.send(&Message::EgoMotion(EgoMotionRepr { ego_speed: 10.0, ego_accel: 0.0, time_gap: 1.5, engage: true }).emit(0))?;
//! let cmd = sim.recv(Duration::from_secs(2))?.expect("AccelCommand");
//! assert_eq!(cmd.raw_id(), 0x100);
//! ecu.stop()?;
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use headway_firmware::controller::{Controller, ControllerConfig};
use headway_firmware::ecu_loop::LockstepClock;
use headway_firmware::wire::MessageKind;

use crate::bus::{self, CanBus};
use crate::ecu::native::Blob;

/// How the ECU on a bus tells time (see the module docs).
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
pub enum BusClock {
    /// Virtual time, one cycle per complete input set.
    #[default]
    Lockstep,
    /// Wall time, one cycle per complete input set (or one period).
    Triggered,
    /// Wall time, free-running 10 Hz.
    Timer,
}

/// Configuration of the ECU on a bus.
///
/// ```
/// let c = headway_hil::ecu::on_bus::OnBusConfig::default();
/// assert_eq!((c.cycle_ms, c.lockstep_timeout_ms), (100, 100));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OnBusConfig {
    /// The controller's configuration (the firmware default, as on the target).
    pub controller: ControllerConfig,
    /// Control period, ms (docs/science.md §1: ΔT = 0.1 s).
    pub cycle_ms: u64,
    /// The clock.
    pub clock: BusClock,
    /// Lockstep/triggered: wall time a cycle waits for incomplete inputs, ms.
    pub lockstep_timeout_ms: u64,
    /// Triggered: wall time after the last cycle when a cycle runs without
    /// complete inputs, ms (1.5 periods: later than the simulator's next
    /// tick, so a timer cycle never pre-empts the inputs).
    pub triggered_timeout_ms: u64,
    /// Lockstep: cycles are announced through [`EcuControl::announce`]
    /// instead of inferred from the input set (see the module docs).
    pub announced: bool,
}

impl Default for OnBusConfig {
    fn default() -> Self {
        Self {
            controller: ControllerConfig::default(),
            cycle_ms: 100,
            clock: BusClock::Lockstep,
            lockstep_timeout_ms: 100,
            announced: false,
            triggered_timeout_ms: 150,
        }
    }
}

/// One announced lockstep cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Announce {
    /// Reboot the ECU (new controller, clock from 0) before this cycle's frames.
    pub reset: bool,
    /// Input frames (`RadarTarget`, `EgoMotion`) the simulator sends for it.
    pub inputs: usize,
}

/// Commands to a running ECU from another thread.
#[derive(Debug, Default)]
pub struct EcuControl {
    /// Stop the ECU loop.
    pub stop: AtomicBool,
    /// Reset the ECU (a reboot: new controller, clock from 0) before it
    /// handles the next frame.
    pub reset: AtomicBool,
    /// Announced cycles not yet run.
    pub schedule: std::sync::Mutex<std::collections::VecDeque<Announce>>,
    /// Cycles run so far.
    pub cycles: AtomicU64,
    /// Resets done so far.
    pub resets: AtomicU64,
}

impl EcuControl {
    /// Announce the next cycle (call before sending its frames).
    pub fn announce(&self, a: Announce) {
        self.schedule
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push_back(a);
    }

    fn next_announce(&self) -> Option<Announce> {
        self.schedule
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .pop_front()
    }
}

struct State<'a> {
    node: Controller<headway_firmware::controller::BlobPolicy<'a>>,
    start: Instant,
    /// Time of the last cycle (virtual in lockstep), ms.
    last_ms: u64,
    last_wall: Instant,
    seen_radar: bool,
    seen_ego: bool,
    started: bool,
    /// The lockstep schedule (wall time: ms since `start`).
    lockstep: LockstepClock,
}

impl<'a> State<'a> {
    fn new(cfg: &OnBusConfig, blob: &'a [u8]) -> Self {
        let now = Instant::now();
        Self {
            node: Controller::new(cfg.controller, blob),
            start: now,
            last_ms: 0,
            last_wall: now,
            seen_radar: false,
            seen_ego: false,
            started: false,
            lockstep: LockstepClock::new(cfg.cycle_ms, cfg.lockstep_timeout_ms.max(1)),
        }
    }

    fn wall_ms(&self) -> u64 {
        u64::try_from(self.start.elapsed().as_millis()).unwrap_or(u64::MAX)
    }
}

/// Run the ECU on `bus` until `control.stop` is set. Errors only when the
/// bus fails.
pub fn run_on_bus(
    bus: &mut dyn CanBus,
    blob: &[u8],
    cfg: &OnBusConfig,
    control: &EcuControl,
) -> Result<()> {
    let cycle = Duration::from_millis(cfg.cycle_ms.max(1));
    let triggered = Duration::from_millis(cfg.triggered_timeout_ms.max(1));
    // Where the bus filters (SocketCAN), the ECU takes only its inputs, as
    // the QEMU bridge's acceptance filter does; elsewhere it ignores the rest.
    bus.set_acceptance_filter(&[MessageKind::RadarTarget.id(), MessageKind::EgoMotion.id()])?;
    let mut st = State::new(cfg, blob);
    let announced = cfg.announced && cfg.clock == BusClock::Lockstep;
    let mut current: Option<Announce> = None;
    let mut inputs = 0usize;
    while !control.stop.load(Ordering::Relaxed) {
        if announced {
            if current.is_none() {
                current = control.next_announce();
                if current.is_some_and(|a| a.reset) {
                    st = State::new(cfg, blob);
                    control.resets.fetch_add(1, Ordering::Relaxed);
                }
            }
            let due = current.is_some_and(|a| inputs >= a.inputs);
            if due {
                current = None;
                inputs = 0;
                st.last_ms = st.last_ms.saturating_add(cfg.cycle_ms);
                for f in &st.node.poll(st.last_ms) {
                    bus.send(f)?;
                }
                control.cycles.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            let wait = if current.is_some() {
                Duration::from_millis(20)
            } else {
                Duration::from_micros(300)
            };
            if let Some(frame) = bus.recv(wait)? {
                // The announcement precedes its frames (and a reset applies
                // before them).
                if current.is_none() {
                    current = control.next_announce();
                    if current.is_some_and(|a| a.reset) {
                        st = State::new(cfg, blob);
                        control.resets.fetch_add(1, Ordering::Relaxed);
                    }
                }
                st.node.receive(st.last_ms.saturating_add(1), &frame);
                if matches!(
                    MessageKind::from_id(frame.raw_id()),
                    Some(MessageKind::RadarTarget | MessageKind::EgoMotion)
                ) {
                    inputs += 1;
                }
            }
            continue;
        }
        if cfg.clock == BusClock::Lockstep {
            let wait = st
                .lockstep
                .wait_ms(st.wall_ms())
                .map_or(Duration::from_millis(20), Duration::from_millis);
            let got =
                bus.recv(wait.clamp(Duration::from_micros(200), Duration::from_millis(20)))?;
            if control.reset.swap(false, Ordering::Relaxed) {
                st = State::new(cfg, blob);
                control.resets.fetch_add(1, Ordering::Relaxed);
            }
            if let Some(frame) = got {
                st.node.receive(st.lockstep.rx_stamp_ms(), &frame);
                st.lockstep.on_frame(st.wall_ms(), frame.raw_id());
            }
            let wall = st.wall_ms();
            if st.lockstep.due(wall) {
                let at = st.lockstep.advance(wall);
                for f in &st.node.poll(at) {
                    bus.send(f)?;
                }
                control.cycles.fetch_add(1, Ordering::Relaxed);
            }
            continue;
        }
        let wait = match cfg.clock {
            BusClock::Timer => cycle.saturating_sub(st.last_wall.elapsed()),
            _ if !st.started => Duration::from_millis(20),
            _ => triggered.saturating_sub(st.last_wall.elapsed()),
        };
        let got = bus.recv(wait.clamp(Duration::from_micros(200), Duration::from_millis(20)))?;
        if control.reset.swap(false, Ordering::Relaxed) {
            st = State::new(cfg, blob);
            control.resets.fetch_add(1, Ordering::Relaxed);
        }
        let mut due = false;
        if let Some(frame) = got {
            st.node.receive(st.wall_ms(), &frame);
            match MessageKind::from_id(frame.raw_id()) {
                Some(MessageKind::RadarTarget) => st.seen_radar = true,
                Some(MessageKind::EgoMotion) => st.seen_ego = true,
                _ => {}
            }
            if !st.started && (st.seen_radar || st.seen_ego) {
                st.started = true;
                st.last_wall = Instant::now();
            }
            due = cfg.clock == BusClock::Triggered && st.seen_radar && st.seen_ego;
        }
        let waited = st.last_wall.elapsed();
        due |= match cfg.clock {
            BusClock::Timer => waited >= cycle,
            _ => st.started && waited >= triggered,
        };
        if due {
            let at = st.wall_ms();
            st.last_ms = at;
            st.last_wall = Instant::now();
            st.seen_radar = false;
            st.seen_ego = false;
            for f in &st.node.poll(at) {
                bus.send(f)?;
            }
            control.cycles.fetch_add(1, Ordering::Relaxed);
        }
    }
    Ok(())
}

/// A native ECU running on a bus on a background thread; stopped on drop.
pub struct BusEcu {
    control: Arc<EcuControl>,
    thread: Option<JoinHandle<Result<()>>>,
}

/// Connect to the bus at `url` and run the ECU with `blob` on a new thread.
pub fn spawn_on_bus(url: &str, blob: Blob, cfg: OnBusConfig) -> Result<BusEcu> {
    let bus = bus::open(url)?;
    spawn_with_bus(move || Ok(bus), blob, cfg)
}

/// Run the ECU on the bus `make` returns, on a new thread.
pub fn spawn_with_bus(
    make: impl FnOnce() -> Result<Box<dyn CanBus>> + Send + 'static,
    blob: Blob,
    cfg: OnBusConfig,
) -> Result<BusEcu> {
    let control = Arc::new(EcuControl::default());
    let c = Arc::clone(&control);
    let thread = std::thread::Builder::new()
        .name("native-ecu-on-bus".into())
        .spawn(move || {
            let mut bus = make()?;
            run_on_bus(bus.as_mut(), blob.bytes(), &cfg, &c)
        })
        .context("spawn the native ECU thread")?;
    Ok(BusEcu {
        control,
        thread: Some(thread),
    })
}

impl BusEcu {
    /// Commands and counters of the running ECU.
    pub fn control(&self) -> &Arc<EcuControl> {
        &self.control
    }

    /// Stop and return the loop's result.
    pub fn stop(mut self) -> Result<()> {
        self.shutdown()
    }

    fn shutdown(&mut self) -> Result<()> {
        self.control.stop.store(true, Ordering::Relaxed);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow::anyhow!("the native ECU thread panicked"))?,
            None => Ok(()),
        }
    }
}

impl Drop for BusEcu {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}
