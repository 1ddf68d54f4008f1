//! `hil-sim run`'s outputs: `hil.json`, `steps.csv` and the candump log of
//! the bus, and running the events in parallel sessions (`--jobs`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use headway_io::events::Event;
use headway_io::output::{OutDir, RunInfo};

use super::faults::FaultSpec;
use super::replay::ReplayResult;
use super::report::{Latency, Metrics};
use super::run::{LoopOutput, StepRow};
use super::session::{run_session, SessionConfig, SessionResult};
use crate::bus::candump;
use crate::bus::socketcand::server::BusStats;
use crate::ecu::native::Blob;

/// `hil.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct HilReport {
    /// Provenance (tool version, configuration).
    pub run: RunInfo,
    /// The events file.
    pub events_file: String,
    /// The policy blob's name and `PolicyId`.
    pub blob: String,
    /// `PolicyId` of the blob.
    pub policy_id: u32,
    /// Safety and behaviour figures (flattened: `events`, `steps`,
    /// `collisions`, `min_gap_m`, `min_ttc_s`, `max_abs_jerk`,
    /// `accel_bound_violations`, `fallback_cycles`, ...).
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Every command equals the in-process replay's.
    pub replay_identical: bool,
    /// Details of the replay check, per parallel session summed.
    pub replay: ReplayResult,
    /// Wall latency from the last input frame to the command, ms
    /// (measurement: not part of the deterministic result).
    pub latency_ms: Latency,
    /// Cycles whose command came more than one period after the inputs.
    pub deadline_misses: usize,
    /// Control cycles (with settle cycles).
    pub cycles: usize,
    /// Wall time of the loops, s (the longest parallel session).
    pub wall_s: f64,
    /// Control cycles per wall second, all sessions together.
    pub cycles_per_s: f64,
    /// Parallel sessions.
    pub jobs: usize,
    /// Bus counters, summed.
    pub bus: BusStats,
    /// `EcuStatus` frames seen and the last `RxErrors`.
    pub status_frames: usize,
    /// The last `EcuStatus.RxErrors`.
    pub last_rx_errors: Option<u8>,
    /// One row per event step.
    pub rows: Vec<StepRow>,
}

/// Results of the sessions of a run, merged in event order.
pub struct Merged {
    /// The merged record (cycles, rows, events).
    pub out: LoopOutput,
    /// Per session.
    pub sessions: Vec<SessionResult>,
}

/// Run `events` in `jobs` parallel sessions (contiguous slices, each with its
/// own bus and ECU). `jobs = 1` is one session. On an existing bus
/// ([`SessionConfig::bus`]) sessions would share it, so only one runs.
pub fn run_parallel(
    events: &[Event],
    blob: &Blob,
    cfg: &SessionConfig,
    fault: &FaultSpec,
    jobs: usize,
    on_listening: &(dyn Fn(std::net::SocketAddr) + Sync),
) -> Result<Merged> {
    if let (Some(url), true) = (&cfg.bus, jobs > 1) {
        anyhow::bail!(
            "--jobs {jobs} with --bus {url}: parallel sessions would share one bus and read each \
             other's frames; use --jobs 1"
        );
    }
    let jobs = jobs.clamp(1, events.len().max(1));
    let chunk = events.len().div_ceil(jobs).max(1);
    let results: Vec<Result<SessionResult>> = std::thread::scope(|s| {
        let handles: Vec<_> = events
            .chunks(chunk)
            .map(|evs| s.spawn(move || run_session(evs, blob, cfg, fault, on_listening)))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a session thread panicked")))
            })
            .collect()
    });
    let mut sessions = Vec::new();
    for (i, r) in results.into_iter().enumerate() {
        sessions.push(r.with_context(|| format!("session {i}"))?);
    }
    let mut out = LoopOutput::default();
    for s in &sessions {
        out.cycles.extend(s.out.cycles.iter().cloned());
        out.rows.extend(s.out.rows.iter().cloned());
        out.events.extend(s.out.events.iter().cloned());
        out.status_frames += s.out.status_frames;
        out.last_rx_errors = s.out.last_rx_errors.or(out.last_rx_errors);
    }
    Ok(Merged { out, sessions })
}

/// Build `hil.json` from merged sessions.
pub fn report(
    merged: &Merged,
    cfg: &SessionConfig,
    events_file: &Path,
    blob_name: &str,
    policy_id: u32,
) -> Result<HilReport> {
    let controller = cfg.native.controller;
    let metrics = super::report::metrics(&merged.out, &controller, cfg.run.cycle_ms as f64 / 1e3);
    let mut replay = ReplayResult {
        identical: true,
        ..Default::default()
    };
    let mut bus = BusStats::default();
    let mut lat = Vec::new();
    let (mut misses, mut wall, mut cycles) = (0, 0.0f64, 0usize);
    for s in &merged.sessions {
        let base = replay.compared;
        replay.identical &= s.replay.identical;
        replay.compared += s.replay.compared;
        replay.mismatches += s.replay.mismatches;
        replay.missing += s.replay.missing;
        if replay.first_mismatch.is_none() {
            replay.first_mismatch = s.replay.first_mismatch.map(|i| i + base);
        }
        bus.frames += s.bus_stats.frames;
        bus.dropped += s.bus_stats.dropped;
        bus.errors += s.bus_stats.errors;
        bus.refused += s.bus_stats.refused;
        lat.extend(s.out.cycles.iter().filter_map(|c| c.latency_ms));
        misses += s.deadline_misses;
        wall = wall.max(s.wall_s);
        cycles += s.out.cycles.len();
    }
    Ok(HilReport {
        run: RunInfo::new(
            "hil-sim run",
            None,
            serde_json::to_value(cfg).context("config as JSON")?,
        ),
        events_file: events_file.display().to_string(),
        blob: blob_name.into(),
        policy_id,
        metrics,
        replay_identical: replay.identical,
        replay,
        latency_ms: Latency::of(lat),
        deadline_misses: misses,
        cycles,
        wall_s: wall,
        cycles_per_s: cycles as f64 / wall.max(1e-9),
        jobs: merged.sessions.len(),
        bus,
        status_frames: merged.out.status_frames,
        last_rx_errors: merged.out.last_rx_errors,
        rows: merged.out.rows.clone(),
    })
}

/// Write `hil.json`, `steps.csv` and `bus.log` (`bus-J.log` per session
/// when there are several) into `out`; returns the paths.
pub fn write(
    out: &OutDir,
    report: &HilReport,
    merged: &Merged,
    channel: &str,
) -> Result<Vec<PathBuf>> {
    let mut paths = vec![
        out.write_json("hil.json", report)?,
        out.write_csv("steps.csv", &report.rows)?,
    ];
    for (i, s) in merged.sessions.iter().enumerate() {
        let name = if merged.sessions.len() == 1 {
            "bus.log".to_string()
        } else {
            format!("bus-{i}.log")
        };
        let text = candump::format_log(channel, s.bus_log.iter().map(|l| (l.time_s, &l.frame)));
        paths.push(out.write_bytes(&name, text.as_bytes())?);
    }
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::session::EcuKind;

    #[test]
    fn parallel_sessions_on_one_socketcan_bus_are_refused_before_anything_opens() {
        let mut cfg = SessionConfig::new(EcuKind::Native);
        cfg.bus = Some("socketcan:vcan0".into());
        let err = run_parallel(&[], &Blob::embedded(), &cfg, &FaultSpec::none(), 2, &|_| ())
            .err()
            .expect("--jobs 2 on one bus");
        assert!(
            err.to_string()
                .contains("--jobs 2 with --bus socketcan:vcan0"),
            "{err:#}"
        );
    }
}
