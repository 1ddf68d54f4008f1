//! `hil-sim faults`: the fault matrix ([`matrix`]) over a fixed sample of
//! test events ([`sample`]), each fault its own session against the
//! fault-free baseline, written to `faults.json`.
//!
//! Expectations, checked per fault and reported, never tuned:
//! - [`Expectation::Tolerated`] (a single lost frame, one cycle of delay):
//!   no collision and the commands within [`MatrixConfig::accel_tolerance_mps2`]
//!   of the baseline's;
//! - [`Expectation::Detected`] (faults the E2E or the plausibility checks,
//!   `headway_firmware::plausibility`, must catch): the ECU
//!   reports the input lost or leaves Active within
//!   [`MatrixConfig::max_detection_cycles`] cycles, in every event;
//! - always: no command outside [-4, 2] m/s², no jerk-limit violation
//!   outside emergency braking.

use std::path::PathBuf;

use anyhow::{Context, Result};
use headway_firmware::controller::Faults;
use headway_firmware::wire::Mode;
use headway_io::events::Event;
use headway_io::output::{OutDir, RunInfo};

use crate::ecu::native::Blob;
use crate::sim::faults::{FaultKind, FaultSpec, Target};
use crate::sim::run::StepRow;
use crate::sim::session::{preflight, run_session, SessionConfig, SessionResult};

/// What a fault is expected to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Expectation {
    /// Within what E2E tolerates: behaviour close to the baseline, no collision.
    Tolerated,
    /// The E2E or plausibility checks must detect it: fallback (or input
    /// lost) within the bound.
    Detected,
    /// Reported as measured (no pass/fail beyond the envelope bounds).
    Measured,
}

/// The matrix's constants.
///
/// ```
/// let c = headway_hil::fault_matrix::MatrixConfig::default();
/// assert_eq!((c.start_step, c.window_steps, c.max_detection_cycles), (50, 30, 3));
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MatrixConfig {
    /// Step (of each event) where windowed faults start: 5 s in [choice].
    pub start_step: usize,
    /// Steps in a window: 3 s [choice].
    pub window_steps: usize,
    /// Seed of the random faults.
    pub seed: u64,
    /// Detection bound, cycles after the first faulty inputs (3).
    pub max_detection_cycles: usize,
    /// Largest command difference from the baseline a tolerated fault may
    /// cause, m/s² [choice].
    pub accel_tolerance_mps2: f64,
    /// Rogue identifier (higher priority than every headway message).
    pub flood_id: u16,
    /// Rogue frames per cycle: 450, about a saturated 500 kbit/s bus
    /// (111-bit frames) for 100 ms [choice].
    pub flood_frames_per_cycle: usize,
}

impl Default for MatrixConfig {
    fn default() -> Self {
        Self {
            start_step: 50,
            window_steps: 30,
            seed: 5,
            max_detection_cycles: 3,
            accel_tolerance_mps2: 0.5,
            flood_id: 0x001,
            flood_frames_per_cycle: 450,
        }
    }
}

/// The matrix: every fault with its expectation.
pub fn matrix(c: &MatrixConfig) -> Vec<(FaultSpec, Expectation)> {
    let f = |name: &str, target, kind, duration| FaultSpec {
        name: name.into(),
        target,
        kind,
        start_step: c.start_step,
        duration_steps: duration,
        seed: c.seed,
    };
    let w = c.window_steps;
    use Expectation::*;
    use Target::*;
    vec![
        (
            f("drop_one_radar", Radar, FaultKind::Drop { rate: 1.0 }, 1),
            Tolerated,
        ),
        (
            f("drop_one_ego", Ego, FaultKind::Drop { rate: 1.0 }, 1),
            Tolerated,
        ),
        (
            f(
                "delay_1_cycle_radar",
                Radar,
                FaultKind::Delay { cycles: 1 },
                w,
            ),
            Tolerated,
        ),
        (
            f(
                "delay_1_cycle_both",
                Both,
                FaultKind::Delay { cycles: 1 },
                w,
            ),
            Tolerated,
        ),
        (
            f(
                "drop_10pct_both",
                Both,
                FaultKind::Drop { rate: 0.1 },
                usize::MAX,
            ),
            Measured,
        ),
        (
            f(
                "delay_3_cycles_radar",
                Radar,
                FaultKind::Delay { cycles: 3 },
                w,
            ),
            Measured,
        ),
        (f("duplicate_both", Both, FaultKind::Duplicate, w), Measured),
        (f("crc_radar", Radar, FaultKind::CrcCorrupt, w), Detected),
        (f("crc_ego", Ego, FaultKind::CrcCorrupt, w), Detected),
        (
            f("counter_freeze_radar", Radar, FaultKind::CounterFreeze, w),
            Detected,
        ),
        (
            f(
                "counter_jump_radar",
                Radar,
                FaultKind::CounterJump { by: 5 },
                w,
            ),
            Detected,
        ),
        // Measured, not expected: the plausibility rule `GapStuck` can see
        // a stuck gap only while |RelSpeed| >= 1 m/s says it must move. With
        // the trained policy following smoothly, the sample's stuck window
        // stays below that and goes undetected; with the synthetic blob it
        // is detected in 8 of 8 events (`hil_sim/README.md`).
        (f("stuck_radar", Radar, FaultKind::Stuck, w), Measured),
        (
            f("out_of_range_radar", Radar, FaultKind::OutOfRange, w),
            Detected,
        ),
        (
            f("out_of_range_ego", Ego, FaultKind::OutOfRange, w),
            Detected,
        ),
        (f("silence_radar", Radar, FaultKind::Silence, w), Detected),
        (f("silence_ego", Ego, FaultKind::Silence, w), Detected),
        (f("ecu_reset", Both, FaultKind::EcuReset, 1), Measured),
        (
            f(
                "rogue_flood",
                Both,
                FaultKind::Flood {
                    id: c.flood_id,
                    frames_per_cycle: c.flood_frames_per_cycle,
                },
                w,
            ),
            Measured,
        ),
    ]
}

/// The fixed sample: `n` events evenly spread over `events` (first, then
/// every `len/n`-th).
///
/// ```
/// let ev: Vec<headway_io::events::Event> = (0..10).map(|i| headway_io::events::Event { id: i.to_string(), dt: 0.1,
///     gap_m: vec![], follower_speed_mps: vec![], relative_speed_mps: vec![], leader_speed_mps: vec![] }).collect();
/// let s = headway_hil::fault_matrix::sample(&ev, 3);
/// assert_eq!(s.iter().map(|e| e.id.as_str()).collect::<Vec<_>>(), ["0", "3", "6"]);
/// ```
pub fn sample(events: &[Event], n: usize) -> Vec<Event> {
    let n = n.clamp(1, events.len().max(1));
    (0..n)
        .filter_map(|i| events.get(i * events.len() / n).cloned())
        .collect()
}

/// [`sample`] of `n` events, refusing what it would silently change:
/// `n = 0`, or more events than there are (errors name `--sample`).
///
/// ```
/// let ev: Vec<headway_io::events::Event> = (0..10).map(|i| headway_io::events::Event { id: i.to_string(), dt: 0.1,
///     gap_m: vec![], follower_speed_mps: vec![], relative_speed_mps: vec![], leader_speed_mps: vec![] }).collect();
/// use headway_hil::fault_matrix::sample_checked;
/// assert_eq!(sample_checked(&ev, 10).unwrap().len(), 10);
/// assert!(sample_checked(&ev, 0).unwrap_err().to_string().contains("--sample 0"));
/// let e = sample_checked(&ev, 11).unwrap_err().to_string();
/// assert!(e.contains("--sample 11") && e.contains("10 events"), "{e}");
/// ```
pub fn sample_checked(events: &[Event], n: usize) -> Result<Vec<Event>> {
    if n == 0 {
        anyhow::bail!("--sample 0: the sample needs at least 1 event");
    }
    if n > events.len() {
        anyhow::bail!(
            "--sample {n}: the events file has {} events; give at most that many",
            events.len()
        );
    }
    Ok(sample(events, n))
}

/// One row of `faults.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct FaultResult {
    /// The fault.
    pub fault: FaultSpec,
    /// What it should do.
    pub expectation: Expectation,
    /// Events that ended in a collision.
    pub collisions: usize,
    /// Their ids.
    pub collision_events: Vec<String>,
    /// Commands outside [-4, 2] m/s².
    pub accel_bound_violations: usize,
    /// Jerk-limit violations outside emergency braking.
    pub jerk_violations: usize,
    /// Largest |jerk| of the commands, m/s³.
    pub max_abs_jerk: f64,
    /// Cycles in Fallback.
    pub fallback_cycles: usize,
    /// Cycles reporting RADAR_LOST or EGO_LOST.
    pub input_lost_cycles: usize,
    /// Largest detection latency over the events, cycles after the first
    /// faulty inputs (0: the command answering them already reports it);
    /// `None`: not detected in any event.
    pub detection_latency_cycles: Option<usize>,
    /// Events in which it was detected (of `events`).
    pub detected_events: usize,
    /// Events run.
    pub events: usize,
    /// The input checks (E2E or plausibility) reported it: an input-lost
    /// bit, or `EcuStatus.RxErrors` above the baseline's.
    pub e2e_reported: bool,
    /// `EcuStatus.RxErrors` at the end.
    pub rx_errors: Option<u8>,
    /// Largest |command - baseline command| at the same step, m/s².
    pub max_accel_dev_mps2: f64,
    /// Smallest gap, m.
    pub min_gap_m: f64,
    /// Every command equals the in-process replay's.
    pub replay_identical: bool,
    /// The expectation held (and the envelope bounds).
    pub meets_expectation: bool,
}

/// `faults.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct FaultsReport {
    /// Provenance (the matrix config, seed).
    pub run: RunInfo,
    /// Events of the sample.
    pub sample_events: Vec<String>,
    /// The faults planned (the baseline not counted), in run order.
    #[serde(default)]
    pub planned: Vec<String>,
    /// Every planned fault has run (`false` in [`PARTIAL_FILE`]).
    #[serde(default)]
    pub complete: bool,
    /// Per fault, the baseline first.
    pub faults: Vec<FaultResult>,
}

/// Inputs of `hil-sim faults`.
pub struct FaultsInputs {
    /// Events CSV.
    pub events_file: PathBuf,
    /// Policy blob.
    pub blob: Blob,
    /// Its name.
    pub blob_name: String,
    /// Session (lockstep).
    pub session: SessionConfig,
    /// Events in the sample.
    pub sample: usize,
    /// Only these faults (empty: all).
    pub only: Vec<String>,
    /// Output folder.
    pub out: PathBuf,
}

fn lost(row: &StepRow, target: Target) -> bool {
    let f = Faults::from_bits(row.faults.unwrap_or(0));
    let radar = f.contains(Faults::RADAR_LOST);
    let ego = f.contains(Faults::EGO_LOST);
    match target {
        Target::Radar => radar,
        Target::Ego => ego,
        Target::Both => radar || ego,
    }
}

/// Evaluate one session against the baseline.
pub fn evaluate(
    spec: &FaultSpec,
    expectation: Expectation,
    r: &SessionResult,
    base: Option<&SessionResult>,
    c: &MatrixConfig,
) -> FaultResult {
    let m = &r.metrics;
    let mut worst: Option<usize> = None;
    let mut detected_events = 0;
    for (id, _, _) in &r.out.events {
        let first = r.out.rows.iter().find(|row| {
            &row.event == id
                && row.step >= spec.start_step
                && (lost(row, spec.target) || row.mode != Some(Mode::Active.raw() as u8))
        });
        if let Some(row) = first {
            detected_events += 1;
            let lat = row.step - spec.start_step;
            worst = Some(worst.map_or(lat, |w| w.max(lat)));
        }
    }
    let base_rx = base.and_then(|b| b.out.last_rx_errors).unwrap_or(0);
    let e2e_reported = m.input_lost_cycles > 0 || r.out.last_rx_errors.unwrap_or(0) > base_rx;
    let mut dev = 0.0f64;
    if let Some(b) = base {
        for row in &r.out.rows {
            let same = b
                .out
                .rows
                .iter()
                .find(|x| x.event == row.event && x.step == row.step);
            if let (Some(a), Some(x)) = (row.accel_cmd_mps2, same.and_then(|x| x.accel_cmd_mps2)) {
                dev = dev.max((a - x).abs());
            }
        }
    }
    let events = r.out.events.len();
    let bounds = m.accel_bound_violations == 0 && m.jerk_violations == 0;
    let meets = bounds
        && match expectation {
            Expectation::Tolerated => m.collisions == 0 && dev <= c.accel_tolerance_mps2,
            Expectation::Detected => {
                detected_events == events && worst.is_some_and(|w| w <= c.max_detection_cycles)
            }
            Expectation::Measured => true,
        };
    FaultResult {
        fault: spec.clone(),
        expectation,
        collisions: m.collisions,
        collision_events: m.collision_events.clone(),
        accel_bound_violations: m.accel_bound_violations,
        jerk_violations: m.jerk_violations,
        max_abs_jerk: m.max_abs_jerk,
        fallback_cycles: m.fallback_cycles,
        input_lost_cycles: m.input_lost_cycles,
        detection_latency_cycles: worst,
        detected_events,
        events,
        e2e_reported,
        rx_errors: r.out.last_rx_errors,
        max_accel_dev_mps2: dev,
        min_gap_m: m.min_gap_m,
        replay_identical: r.replay.identical,
        meets_expectation: meets,
    }
}

/// The faults of the matrix to run: all, or those named in `only` (each
/// name checked), each checked with [`preflight`] on `session`, all before
/// anything runs. Errors name the flag or the fault.
///
/// ```
/// use headway_hil::fault_matrix::{planned, MatrixConfig};
/// use headway_hil::sim::session::{EcuKind, SessionConfig};
/// let c = MatrixConfig::default();
/// let s = SessionConfig::new(EcuKind::Native);
/// assert_eq!(planned(&c, &s, &[]).unwrap().len(), headway_hil::fault_matrix::matrix(&c).len());
/// let e = planned(&c, &s, &["no_such".into()]).unwrap_err();
/// assert!(e.to_string().contains("--only no_such"), "{e}");
/// // --ecu qemu without QEMU: refused before anything runs.
/// let e = planned(&c, &SessionConfig::new(EcuKind::Qemu), &["ecu_reset".into()]).unwrap_err();
/// assert!(format!("{e:#}").contains("--ecu qemu needs"), "{e:#}");
/// ```
pub fn planned(
    c: &MatrixConfig,
    session: &SessionConfig,
    only: &[String],
) -> Result<Vec<(FaultSpec, Expectation)>> {
    let all = matrix(c);
    for o in only {
        if !all.iter().any(|(s, _)| &s.name == o) {
            anyhow::bail!(
                "--only {o}: no such fault (known: {})",
                all.iter()
                    .map(|(s, _)| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    let plan: Vec<_> = all
        .into_iter()
        .filter(|(s, _)| only.is_empty() || only.contains(&s.name))
        .collect();
    preflight(session, &FaultSpec::none()).context("the baseline")?;
    for (spec, _) in &plan {
        preflight(session, spec).with_context(|| format!("fault {}", spec.name))?;
    }
    Ok(plan)
}

/// Run `plan` (from [`planned`]) over `events`, the baseline first;
/// `done` gets the results so far after each (to write them as they
/// come).
pub fn run_matrix(
    events: &[Event],
    blob: &Blob,
    session: &SessionConfig,
    c: &MatrixConfig,
    plan: &[(FaultSpec, Expectation)],
    mut done: impl FnMut(&[FaultResult]) -> Result<()>,
) -> Result<Vec<FaultResult>> {
    let none = run_session(events, blob, session, &FaultSpec::none(), |_| ())
        .context("the baseline (no fault)")?;
    let mut out = vec![evaluate(
        &FaultSpec::none(),
        Expectation::Measured,
        &none,
        None,
        c,
    )];
    done(&out)?;
    for (spec, exp) in plan {
        let r = run_session(events, blob, session, spec, |_| ())
            .with_context(|| format!("fault {}", spec.name))?;
        let res = evaluate(spec, *exp, &r, Some(&none), c);
        eprintln!(
            "hil-sim faults: {:<22} collisions {} bounds {} jerk {} fallback {:>4} detected {:?} e2e {} dev {:.3} meets {}",
            spec.name, res.collisions, res.accel_bound_violations, res.jerk_violations, res.fallback_cycles,
            res.detection_latency_cycles, res.e2e_reported, res.max_accel_dev_mps2, res.meets_expectation
        );
        out.push(res);
        done(&out)?;
    }
    Ok(out)
}

/// The file the results so far go to while `hil-sim faults` runs
/// (atomically, after each fault); removed once `faults.json` is written,
/// so an interrupted run keeps what finished and leaves an earlier
/// `faults.json` as it was.
///
/// ```
/// assert_eq!(headway_hil::fault_matrix::PARTIAL_FILE, "faults.partial.json");
/// ```
pub const PARTIAL_FILE: &str = "faults.partial.json";

/// `hil-sim faults`: run and write `faults.json`.
pub fn run(inputs: &FaultsInputs) -> Result<()> {
    let events = headway_io::events::read_events(&inputs.events_file)?;
    let c = MatrixConfig::default();
    let plan = planned(&c, &inputs.session, &inputs.only)?;
    let sample = sample_checked(&events, inputs.sample)?;
    let report_of = |faults: Vec<FaultResult>, complete: bool| FaultsReport {
        run: RunInfo::new(
            "hil-sim faults",
            Some(c.seed),
            serde_json::json!({ "matrix": c, "session": inputs.session, "blob": inputs.blob_name,
                "events_file": inputs.events_file.display().to_string() }),
        ),
        sample_events: sample.iter().map(|e| e.id.clone()).collect(),
        planned: plan.iter().map(|(s, _)| s.name.clone()).collect(),
        complete,
        faults,
    };
    let out = OutDir::create(&inputs.out)?;
    let results = run_matrix(
        &sample,
        &inputs.blob,
        &inputs.session,
        &c,
        &plan,
        |so_far| {
            out.write_json(PARTIAL_FILE, &report_of(so_far.to_vec(), false))
                .map(|_| ())
        },
    )?;
    let report = report_of(results, true);
    let p = out.write_json("faults.json", &report)?;
    std::fs::remove_file(out.join(PARTIAL_FILE))
        .with_context(|| format!("remove {}", out.join(PARTIAL_FILE).display()))?;
    let failing: Vec<&str> = report
        .faults
        .iter()
        .filter(|f| !f.meets_expectation)
        .map(|f| f.fault.name.as_str())
        .collect();
    println!(
        "hil-sim faults: {} faults over {} events -> {}; expectation not met: {}",
        report.faults.len() - 1,
        report.sample_events.len(),
        p.display(),
        if failing.is_empty() {
            "none".to_string()
        } else {
            failing.join(", ")
        }
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::socketcand::server::BusStats;
    use crate::sim::replay::ReplayResult;
    use crate::sim::report::{Latency, Metrics};
    use crate::sim::run::LoopOutput;

    /// A number per kind, by an exhaustive match: a new kind does not
    /// compile here until it is counted, and then fails
    /// `every_kind_is_in_the_matrix` until the matrix has it.
    fn kind_index(k: &FaultKind) -> usize {
        match k {
            FaultKind::None => 0,
            FaultKind::Drop { .. } => 1,
            FaultKind::Delay { .. } => 2,
            FaultKind::Duplicate => 3,
            FaultKind::CrcCorrupt => 4,
            FaultKind::CounterFreeze => 5,
            FaultKind::CounterJump { .. } => 6,
            FaultKind::Stuck => 7,
            FaultKind::OutOfRange => 8,
            FaultKind::Silence => 9,
            FaultKind::EcuReset => 10,
            FaultKind::Flood { .. } => 11,
        }
    }

    #[test]
    fn every_kind_is_in_the_matrix_under_a_unique_name() {
        let m = matrix(&MatrixConfig::default());
        let mut seen = [false; 12];
        seen[kind_index(&FaultKind::None)] = true; // the baseline, run apart
        for (s, _) in &m {
            seen[kind_index(&s.kind)] = true;
        }
        assert!(
            seen.iter().all(|&s| s),
            "kinds missing from the matrix: {seen:?}"
        );
        let mut names: Vec<&str> = m.iter().map(|(s, _)| s.name.as_str()).collect();
        names.sort_unstable();
        let n = names.len();
        names.dedup();
        assert_eq!(names.len(), n, "fault names are unique");
        assert!(!names.contains(&"none"), "`none` is the baseline's name");
    }

    /// The schedule: every fault starts at the matrix's start step, seeded
    /// with its seed; windowed ones last the window, the single-frame ones
    /// one step, the background drop the whole event.
    #[test]
    fn every_fault_is_scheduled_from_the_matrix_config() {
        let c = MatrixConfig {
            start_step: 17,
            window_steps: 4,
            seed: 99,
            ..MatrixConfig::default()
        };
        for (s, _) in matrix(&c) {
            assert_eq!((s.start_step, s.seed), (17, 99), "{}", s.name);
            let want = match s.name.as_str() {
                "drop_one_radar" | "drop_one_ego" | "ecu_reset" => 1,
                "drop_10pct_both" => usize::MAX,
                _ => 4,
            };
            assert_eq!(s.duration_steps, want, "{}", s.name);
            assert!(s.active(17) && !s.active(16), "{}", s.name);
            if let FaultKind::Flood {
                id,
                frames_per_cycle,
            } = s.kind
            {
                assert_eq!(
                    (id, frames_per_cycle),
                    (c.flood_id, c.flood_frames_per_cycle)
                );
            }
        }
    }

    #[test]
    fn what_the_input_checks_must_catch_is_expected_detected() {
        for (s, e) in matrix(&MatrixConfig::default()) {
            let must_detect = matches!(
                s.kind,
                FaultKind::CrcCorrupt
                    | FaultKind::CounterFreeze
                    | FaultKind::CounterJump { .. }
                    | FaultKind::OutOfRange
                    | FaultKind::Silence
            );
            assert_eq!(e == Expectation::Detected, must_detect, "{}", s.name);
            let tolerable = match s.kind {
                FaultKind::Drop { rate } => rate == 1.0 && s.duration_steps == 1,
                FaultKind::Delay { cycles } => cycles == 1,
                _ => false,
            };
            assert_eq!(e == Expectation::Tolerated, tolerable, "{}", s.name);
        }
    }

    #[test]
    fn the_sample_is_spread_and_never_out_of_range() {
        let ev = |n: usize| -> Vec<Event> {
            (0..n)
                .map(|i| Event {
                    id: i.to_string(),
                    dt: 0.1,
                    gap_m: vec![],
                    follower_speed_mps: vec![],
                    relative_speed_mps: vec![],
                    leader_speed_mps: vec![],
                })
                .collect()
        };
        let ids = |e: Vec<Event>| e.into_iter().map(|e| e.id).collect::<Vec<_>>();
        assert_eq!(ids(sample(&ev(10), 3)), ["0", "3", "6"]);
        assert_eq!(
            ids(sample(&ev(3), 8)),
            ["0", "1", "2"],
            "more than there are"
        );
        assert_eq!(ids(sample(&ev(5), 0)), ["0"], "at least one");
        assert!(sample(&ev(0), 4).is_empty());
    }

    fn row(event: &str, step: usize, mode: Mode, faults: Faults, accel: f64) -> StepRow {
        StepRow {
            event: event.into(),
            step,
            t_s: step as f64 * 0.1,
            gap_m: 20.0,
            speed_mps: 10.0,
            leader_speed_mps: 10.0,
            sent_gap_m: Some(20.0),
            sent_rel_speed_mps: Some(0.0),
            sent_ego_speed_mps: Some(10.0),
            sent_ego_accel_mps2: Some(0.0),
            sent_time_gap_s: Some(1.5),
            accel_cmd_mps2: Some(accel),
            mode: Some(mode.raw() as u8),
            faults: Some(faults.bits()),
            command_counter: Some((step % 16) as u8),
            applied_accel_mps2: accel,
        }
    }

    fn session(rows: Vec<StepRow>, metrics: Metrics, rx_errors: Option<u8>) -> SessionResult {
        let mut events: Vec<(String, usize, bool)> = Vec::new();
        for r in &rows {
            if !events.iter().any(|(id, _, _)| *id == r.event) {
                events.push((r.event.clone(), 0, false));
            }
        }
        SessionResult {
            out: LoopOutput {
                rows,
                events,
                last_rx_errors: rx_errors,
                ..LoopOutput::default()
            },
            replay: ReplayResult {
                identical: true,
                ..ReplayResult::default()
            },
            metrics,
            latency: Latency::default(),
            deadline_misses: 0,
            bus_log: Vec::new(),
            bus_stats: BusStats::default(),
            wall_s: 1.0,
            cycles_per_s: 1.0,
            ecu_resets: 0,
        }
    }

    /// Two events, 60 steps, all Active; `edit` marks the fault's effect.
    fn rows(edit: impl Fn(&str, usize) -> Option<(Mode, Faults)>) -> Vec<StepRow> {
        let mut v = Vec::new();
        for e in ["a", "b"] {
            for k in 0..60 {
                let (mode, faults) = edit(e, k).unwrap_or((Mode::Active, Faults::NONE));
                v.push(row(e, k, mode, faults, 0.5));
            }
        }
        v
    }

    fn radar_spec() -> FaultSpec {
        matrix(&MatrixConfig::default())
            .into_iter()
            .find(|(s, _)| s.name == "crc_radar")
            .unwrap()
            .0
    }

    #[test]
    fn detection_latency_is_the_worst_event_from_the_window_start() {
        let c = MatrixConfig::default();
        let s = radar_spec();
        // Event a: RADAR_LOST one cycle after the start; event b: Fallback
        // three cycles after. Before the window a lost bit does not count.
        let r = session(
            rows(|e, k| match (e, k) {
                (_, 10) => Some((Mode::Active, Faults::RADAR_LOST)),
                ("a", 51) => Some((Mode::Active, Faults::RADAR_LOST)),
                ("b", 53) => Some((Mode::Fallback, Faults::NONE)),
                _ => None,
            }),
            Metrics::default(),
            None,
        );
        let res = evaluate(&s, Expectation::Detected, &r, None, &c);
        assert_eq!((res.detected_events, res.events), (2, 2));
        assert_eq!(res.detection_latency_cycles, Some(3));
        assert!(res.meets_expectation);
        // One cycle slower than the bound: not met.
        let tight = MatrixConfig {
            max_detection_cycles: 2,
            ..c.clone()
        };
        assert!(!evaluate(&s, Expectation::Detected, &r, None, &tight).meets_expectation);
        // EGO_LOST does not detect a radar fault.
        let r = session(
            rows(|_, k| (k == 51).then_some((Mode::Active, Faults::EGO_LOST))),
            Metrics::default(),
            None,
        );
        let res = evaluate(&s, Expectation::Detected, &r, None, &c);
        assert_eq!(
            (res.detected_events, res.detection_latency_cycles),
            (0, None)
        );
        assert!(!res.meets_expectation);
    }

    #[test]
    fn a_fault_detected_in_one_event_of_two_is_not_detected() {
        let c = MatrixConfig::default();
        let r = session(
            rows(|e, k| (e == "a" && k == 50).then_some((Mode::Fallback, Faults::NONE))),
            Metrics::default(),
            None,
        );
        let res = evaluate(&radar_spec(), Expectation::Detected, &r, None, &c);
        assert_eq!(
            (res.detected_events, res.detection_latency_cycles),
            (1, Some(0))
        );
        assert!(!res.meets_expectation);
    }

    #[test]
    fn tolerated_means_no_collision_and_close_to_the_baseline() {
        let c = MatrixConfig::default();
        let s = radar_spec();
        let base = session(rows(|_, _| None), Metrics::default(), Some(0));
        let shifted = |d: f64| {
            let mut v = rows(|_, _| None);
            v[70].accel_cmd_mps2 = Some(0.5 + d);
            session(v, Metrics::default(), Some(0))
        };
        let ok = evaluate(&s, Expectation::Tolerated, &shifted(0.5), Some(&base), &c);
        assert!(ok.meets_expectation && (ok.max_accel_dev_mps2 - 0.5).abs() < 1e-12);
        let far = evaluate(&s, Expectation::Tolerated, &shifted(0.51), Some(&base), &c);
        assert!(!far.meets_expectation);
        let crash = session(
            rows(|_, _| None),
            Metrics {
                collisions: 1,
                ..Metrics::default()
            },
            Some(0),
        );
        assert!(!evaluate(&s, Expectation::Tolerated, &crash, Some(&base), &c).meets_expectation);
    }

    #[test]
    fn the_envelope_bounds_hold_for_every_expectation() {
        let c = MatrixConfig::default();
        for m in [
            Metrics {
                accel_bound_violations: 1,
                ..Metrics::default()
            },
            Metrics {
                jerk_violations: 1,
                ..Metrics::default()
            },
        ] {
            let r = session(rows(|_, _| None), m, None);
            for e in [Expectation::Measured, Expectation::Tolerated] {
                assert!(!evaluate(&radar_spec(), e, &r, None, &c).meets_expectation);
            }
        }
        let r = session(rows(|_, _| None), Metrics::default(), None);
        assert!(evaluate(&radar_spec(), Expectation::Measured, &r, None, &c).meets_expectation);
    }

    #[test]
    fn the_input_checks_report_a_fault_by_bits_or_rx_errors_above_the_baseline() {
        let c = MatrixConfig::default();
        let s = radar_spec();
        let base = session(rows(|_, _| None), Metrics::default(), Some(2));
        let with = |lost: usize, rx: Option<u8>| {
            let m = Metrics {
                input_lost_cycles: lost,
                ..Metrics::default()
            };
            evaluate(
                &s,
                Expectation::Measured,
                &session(rows(|_, _| None), m, rx),
                Some(&base),
                &c,
            )
            .e2e_reported
        };
        assert!(with(1, Some(2)), "an input-lost bit");
        assert!(with(0, Some(3)), "more receive errors than the baseline");
        assert!(!with(0, Some(2)), "as many as the baseline");
        assert!(!with(0, None));
    }
}
