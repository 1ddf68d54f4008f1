//! `headway export`: an ONNX actor to the firmware's `.hwp` policy blob
//! (`policy_export`: tract float reference, per-layer fixed-point scales
//! from the weights and from calibration states) with its quantisation
//! report, plus the closed-loop divergence between the float policy and the
//! firmware controller (safety envelope off) over the test events, in the
//! environment of `docs/science.md` §1.
//!
//! Writes into `--out`:
//! - `policy.hwp`: the blob;
//! - `quant_report.json` (with [`RunInfo`]) and `quant_report.md`: scales,
//!   open-loop error max/mean |a_fixed − a_float| over the calibration states
//!   (NGSIM test states at T = 1.0/1.5/2.0 s plus the envelope grid), and the
//!   closed-loop divergence;
//! - `closed_loop.csv`: one row per episode (event × T).

use std::path::Path;

use anyhow::{bail, Context, Result};
use headway_firmware::controller::ControllerConfig;
use headway_firmware::envelope::Mode;
use headway_policy_export::calib::event_rows;
use headway_policy_export::export::{export, ExportConfig};
use headway_policy_export::report::{ClosedLoop, QuantReport};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::actor_onnx::ActorOnnx;
use headway_io::events::read_events;
use headway_io::events::Event;
use headway_io::output::{OutDir, RunInfo};
use headway_rl::env::{CarFollowingEnv, EnvConfig, Obs};
use headway_rl::td3::Policy;
use headway_sim::models::command_lag::{alpha_at, lagged_command};
use headway_sim::models::firmware::{CycleDriver, CycleSchedule, EcuInputs};

/// The firmware controller in the loop: one `RadarTarget` and one
/// `EgoMotion` frame per 100 ms cycle (E2E counters and CRCs included), the
/// `AccelCommand` back, through the one firmware-cycle driver
/// ([`CycleDriver`]: frames at `100 k` ms, the poll 1 ms later). The
/// envelope is off: the pure fixed-point policy.
///
/// ```
/// # use headway_report::commands::export::FirmwareLoop;
/// let err = FirmwareLoop::new(b"not a blob").unwrap_err();
/// assert!(err.to_string().contains("policy blob"));
/// ```
#[derive(Debug, Clone)]
pub struct FirmwareLoop<'a> {
    ecu: CycleDriver<'a>,
}

impl<'a> FirmwareLoop<'a> {
    /// When the frames arrive and the controller is polled.
    const SCHEDULE: CycleSchedule = CycleSchedule::frames_then_poll(100, 1);

    /// A controller on `blob` with [`ControllerConfig::default`] but the
    /// envelope and the domain rules disabled (never so on the ECU).
    pub fn new(blob: &'a [u8]) -> Result<Self> {
        let mut cfg = ControllerConfig::default();
        cfg.envelope.enabled = false;
        // The bare fixed-point policy everywhere, also beyond the domain
        // the export validates (the closed loop measures quantisation).
        cfg.enforce_domain = false;
        let ecu = CycleDriver::new(cfg, blob, Self::SCHEDULE);
        if let Some(e) = ecu.controller().blob_error() {
            bail!("the controller refuses the blob: {e}");
        }
        Ok(Self { ecu })
    }

    /// Restart (a new episode: a fresh controller state, counters from 0).
    pub fn reset(&mut self) {
        self.ecu.reset();
    }

    /// One cycle: send the state `obs` (and the last realised acceleration)
    /// as frames, return the command in m/s². Errors if the controller is
    /// not in Active (it engages on the first cycle with valid inputs).
    ///
    /// ```
    /// use headway_report::commands::export::FirmwareLoop;
    /// use headway_rl::env::Obs;
    /// use headway_policy_export::{calib::Calibration, quant::quantise, FloatActor};
    /// let calib = Calibration::new(&[], &Default::default()).subsample(50);
    /// let q = quantise(&FloatActor::zeros(4, &[8]), &calib, &Default::default()).unwrap();
    /// let mut ecu = FirmwareLoop::new(q.blob.bytes()).unwrap();
    /// let obs = Obs { speed_mps: 10.0, rel_speed_mps: 0.0, gap_m: 20.0, time_gap_s: 1.5 };
    /// assert_eq!(ecu.command(&obs, 0.0).unwrap(), -1.0); // zero weights: the centre of [-4, 2]
    /// ```
    pub fn command(&mut self, obs: &Obs, accel_mps2: f64) -> Result<f64> {
        let inputs = EcuInputs::tracked(
            obs.gap_m,
            obs.rel_speed_mps,
            obs.speed_mps,
            accel_mps2,
            obs.time_gap_s,
        );
        let out = self.ecu.step(&inputs).output;
        if out.mode != Mode::Active {
            bail!(
                "the controller is in {:?}, not Active, at cycle {} (faults {:?})",
                out.mode,
                self.ecu.cycles() - 1,
                out.faults
            );
        }
        Ok(f64::from(out.command_milli) / 1000.0)
    }
}

/// One `closed_loop.csv` row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Event id.
    pub event: String,
    /// Time gap T, s.
    pub time_gap_s: f64,
    /// Steps compared.
    pub steps: usize,
    /// Largest |v_float − v_fixed|, m/s.
    pub max_speed_diff_mps: f64,
    /// Largest |S_float − S_fixed|, m.
    pub max_gap_diff_m: f64,
    /// Largest |a_float − a_fixed|, m/s².
    pub max_command_diff_mps2: f64,
    /// The float policy collided.
    pub collided_float: bool,
    /// The firmware controller collided.
    pub collided_fixed: bool,
}

/// Follows every event at every time gap twice, with the float `policy`
/// and with the firmware controller on `blob` (envelope off), each in its
/// own environment (docs/science.md §1 dynamics), and compares speeds and gaps step by
/// step. The blob's command lag (§9.11) follows the float policy too, from
/// the same initial acceleration, so the two differ by quantisation only. An episode ends at the end of the event or when either loop
/// collides.
///
/// ```no_run
/// # fn demo(p: &headway_rl::td3::Policy, blob: &[u8], ev: &[headway_io::events::Event]) -> anyhow::Result<()> {
/// let cfg = headway_rl::env::EnvConfig::default();
/// let (summary, rows) = headway_report::commands::export::closed_loop(p, blob, ev, &cfg, &[1.0, 1.5, 2.0], "events.csv")?;
/// assert_eq!(rows.len(), summary.episodes);
/// # Ok(()) }
/// ```
pub fn closed_loop(
    policy: &Policy,
    blob: &[u8],
    events: &[Event],
    env_cfg: &EnvConfig,
    time_gaps_s: &[f64],
    events_file: &str,
) -> Result<(ClosedLoop, Vec<EpisodeRow>)> {
    let mut float_env = CarFollowingEnv::new(events.to_vec(), env_cfg.clone())?;
    let mut fixed_env = CarFollowingEnv::new(events.to_vec(), env_cfg.clone())?;
    let mut ecu = FirmwareLoop::new(blob)?;
    let lag = headway_firmware::policy::Policy::load(blob)
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .header()
        .command_lag
        .clone();
    let bar = ProgressBar::new((events.len() * time_gaps_s.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template("closed loop {bar:30} {pos}/{len} episodes, ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut rows = Vec::new();
    let mut sum = ClosedLoop {
        events_file: events_file.into(),
        events: events.len(),
        time_gaps_s: time_gaps_s.to_vec(),
        envelope_enabled: false,
        ..Default::default()
    };
    for (e, ev) in events.iter().enumerate() {
        for &t in time_gaps_s {
            let mut of = float_env.reset_to(e, t);
            let mut oq = fixed_env.reset_to(e, t);
            ecu.reset();
            let mut aq = env_cfg.initial_accel_mps2;
            let mut af = env_cfg.initial_accel_mps2;
            let mut row = EpisodeRow {
                event: ev.id.clone(),
                time_gap_s: t,
                steps: 0,
                max_speed_diff_mps: 0.0,
                max_gap_diff_m: 0.0,
                max_command_diff_mps2: 0.0,
                collided_float: false,
                collided_fixed: false,
            };
            loop {
                let cf = lagged_command(af, policy.act(&of.to_array()), alpha_at(&lag, t));
                af = cf;
                let cq = ecu
                    .command(&oq, aq)
                    .with_context(|| format!("event {} at T = {t} s", ev.id))?;
                let (sf, sq) = (float_env.step(cf), fixed_env.step(cq));
                row.steps += 1;
                row.max_command_diff_mps2 = row.max_command_diff_mps2.max((cf - cq).abs());
                row.max_speed_diff_mps = row
                    .max_speed_diff_mps
                    .max((sf.obs.speed_mps - sq.obs.speed_mps).abs());
                row.max_gap_diff_m = row.max_gap_diff_m.max((sf.obs.gap_m - sq.obs.gap_m).abs());
                row.collided_float |= sf.terminated;
                row.collided_fixed |= sq.terminated;
                (of, oq, aq) = (sf.obs, sq.obs, sq.accel_mps2);
                if sf.terminated || sq.terminated || sf.truncated || sq.truncated {
                    break;
                }
            }
            sum.episodes += 1;
            sum.steps += row.steps;
            sum.collisions_float += usize::from(row.collided_float);
            sum.collisions_fixed += usize::from(row.collided_fixed);
            sum.max_speed_diff_mps = sum.max_speed_diff_mps.max(row.max_speed_diff_mps);
            sum.max_command_diff_mps2 = sum.max_command_diff_mps2.max(row.max_command_diff_mps2);
            if row.max_gap_diff_m >= sum.max_gap_diff_m {
                sum.max_gap_diff_m = row.max_gap_diff_m;
                sum.worst_episode = format!("event {} at T = {t} s", ev.id);
            }
            sum.mean_episode_max_speed_diff_mps += row.max_speed_diff_mps;
            sum.mean_episode_max_gap_diff_m += row.max_gap_diff_m;
            rows.push(row);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let n = sum.episodes.max(1) as f64;
    sum.mean_episode_max_speed_diff_mps /= n;
    sum.mean_episode_max_gap_diff_m /= n;
    Ok((sum, rows))
}

/// Quantise the ONNX actor `onnx` into `out/policy.hwp` with its
/// quantisation report (`quant_report.json`/`.md`) and the closed-loop
/// divergence over the events of `events_path` (`closed_loop.csv`); nothing
/// is written when any step fails.
pub fn export_to(onnx: &Path, events_path: &Path, out: &Path) -> Result<QuantReport> {
    export_with(onnx, events_path, None, None, out)
}

/// The training config of the actor at `onnx`: `config` if given, else
/// `td3.toml` beside the ONNX file if there is one, else the defaults
/// (`configs/td3.toml` parses to them); with the file it came from.
///
/// ```
/// use headway_report::commands::export::training_config_for;
/// let dir = tempfile::tempdir().unwrap();
/// let (cfg, from) = training_config_for(&dir.path().join("actor.onnx"), None).unwrap();
/// assert_eq!((cfg.env.time_gaps_s, from), (vec![1.0, 1.5, 2.0], None));
/// std::fs::write(dir.path().join("td3.toml"), "[env]\ntime_gaps_s = [1.2, 1.8]\n").unwrap();
/// let (cfg, from) = training_config_for(&dir.path().join("actor.onnx"), None).unwrap();
/// assert_eq!(cfg.env.time_gaps_s, vec![1.2, 1.8]);
/// assert!(from.unwrap().ends_with("td3.toml"));
/// ```
pub fn training_config_for(
    onnx: &Path,
    config: Option<&Path>,
) -> Result<(headway_rl::td3::Td3Config, Option<std::path::PathBuf>)> {
    let beside = onnx.with_file_name("td3.toml");
    let path = match config {
        Some(p) => Some(p.to_path_buf()),
        None => beside.is_file().then_some(beside),
    };
    match path {
        Some(p) => Ok((headway_rl::td3::Td3Config::load(&p)?, Some(p))),
        None => Ok((headway_rl::td3::Td3Config::default(), None)),
    }
}

/// [`export_to`] with the training config `config` (see
/// [`training_config_for`]): its `env` is the closed loop's environment and
/// its `env.time_gaps_s` the calibration's time gaps, so the blob's
/// validated time-gap range is the one the policy was trained on; and with
/// the command lag of the `command_lag.toml` at `command_lag` (default: the
/// one beside the ONNX file, if any; [`super::command_lag`]).
pub fn export_with(
    onnx: &Path,
    events_path: &Path,
    config: Option<&Path>,
    command_lag: Option<&Path>,
    out: &Path,
) -> Result<QuantReport> {
    let events = read_events(events_path)?;
    if events.is_empty() {
        bail!("{}: no events", events_path.display());
    }
    let rows = event_rows(&events);
    let (training, training_file) = training_config_for(onnx, config)?;
    let mut cfg = ExportConfig::default();
    cfg.grid.time_gaps_s = training.env.time_gaps_s.iter().map(|&t| t as f32).collect();
    let lag_file = command_lag
        .map(Path::to_path_buf)
        .or_else(|| super::command_lag::beside(onnx));
    if let Some(p) = &lag_file {
        cfg.command_lag = super::command_lag::read(p)?;
    }
    let env_cfg = EnvConfig::default();
    let time_gaps: Vec<f64> = cfg.grid.time_gaps_s.iter().map(|&t| f64::from(t)).collect();
    let config = serde_json::json!({
        "onnx": onnx.display().to_string(),
        "events": events_path.display().to_string(),
        "training_config": training_file.as_ref().map(|p| p.display().to_string()),
        "command_lag_file": lag_file.as_ref().map(|p| p.display().to_string()),
        "export": &cfg,
        "env": &env_cfg,
        "controller": "ControllerConfig::default() with envelope.enabled = false and enforce_domain = false",
    });
    let run = RunInfo::new("export", None, config);
    let out = OutDir::create(out)?;
    let mut exported = export(
        onnx,
        &rows,
        Some(events_path.display().to_string()),
        &cfg,
        serde_json::to_value(&run)?,
    )?;
    let policy = Policy::from_float_actor(&exported.actor)
        .with_context(|| format!("{}: not a headway policy", onnx.display()))?;
    let (summary, episodes) = closed_loop(
        &policy,
        exported.quantised.blob.bytes(),
        &events,
        &env_cfg,
        &time_gaps,
        &events_path.display().to_string(),
    )?;
    exported.report.closed_loop = Some(summary);
    out.write_bytes("policy.hwp", exported.quantised.blob.bytes())?;
    out.write_json("quant_report.json", &exported.report)?;
    out.write_bytes("quant_report.md", exported.report.to_markdown().as_bytes())?;
    out.write_csv("closed_loop.csv", &episodes)?;
    Ok(exported.report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use headway_rl::td3::Td3Config;
    use rand::SeedableRng;

    /// Two events: a sinusoidal leader and a braking one.
    fn events(dir: &std::path::Path) -> std::path::PathBuf {
        let n = 201;
        let mk = |id: &str, vl: Vec<f64>, v0: f64, s0: f64| Event {
            id: id.into(),
            dt: 0.1,
            gap_m: vec![s0; n],
            follower_speed_mps: vec![v0; n],
            relative_speed_mps: vl.iter().map(|v| v - v0).collect(),
            leader_speed_mps: vl,
        };
        let sine = (0..n)
            .map(|i| 14.0 + 3.0 * (i as f64 * 0.04).sin())
            .collect();
        let brake = (0..n).map(|i| (20.0 - 0.1 * i as f64).max(5.0)).collect();
        let p = dir.join("ev.csv");
        headway_io::events::write_events(
            &p,
            &[mk("1", sine, 14.0, 30.0), mk("2", brake, 20.0, 40.0)],
        )
        .unwrap();
        p
    }

    #[test]
    fn export_writes_blob_and_reports_with_a_small_closed_loop_divergence() {
        let dir = tempfile::tempdir().unwrap();
        let ev = events(dir.path());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let policy = Policy::new(&Td3Config::default(), &mut rng).unwrap();
        let onnx = dir.path().join("actor.onnx");
        std::fs::write(&onnx, policy.to_onnx().unwrap()).unwrap();
        let out = dir.path().join("export");
        export_to(&onnx, &ev, &out).unwrap();
        for f in [
            "policy.hwp",
            "quant_report.json",
            "quant_report.md",
            "closed_loop.csv",
        ] {
            assert!(out.join(f).is_file(), "{f}");
        }
        let report: headway_policy_export::report::QuantReport =
            serde_json::from_slice(&std::fs::read(out.join("quant_report.json")).unwrap()).unwrap();
        assert_eq!(report.run["command"], "export");
        assert!(report.open_loop.goal_met, "{:?}", report.open_loop.all);
        let c = report.closed_loop.expect("closed loop measured");
        assert_eq!((c.events, c.episodes), (2, 6));
        assert!(!c.envelope_enabled);
        assert!(c.steps >= 6 * 150, "{}", c.steps);
        // The loops do diverge (wire resolution, fixed point) but only a little.
        assert!(
            c.max_speed_diff_mps > 0.0 && c.max_speed_diff_mps < 0.05,
            "{c:?}"
        );
        assert!(c.max_gap_diff_m > 0.0 && c.max_gap_diff_m < 0.5, "{c:?}");
        assert!(c.max_command_diff_mps2 < 0.02, "{c:?}");
        // The blob is what the firmware loads, with the reported id.
        let blob = std::fs::read(out.join("policy.hwp")).unwrap();
        let aligned = headway_policy_export::quant::AlignedBlob::new(&blob);
        let p = headway_firmware::policy::Policy::load(aligned.bytes()).unwrap();
        assert_eq!(format!("{:#010x}", p.id()), report.policy_id);
    }

    #[test]
    fn the_firmware_loop_follows_the_float_policy() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let policy = Policy::new(&Td3Config::default(), &mut rng).unwrap();
        let calib = headway_policy_export::calib::Calibration::new(&[], &Default::default());
        let q = headway_policy_export::quant::quantise(
            &policy.to_float_actor(),
            &calib.subsample(7),
            &Default::default(),
        )
        .unwrap();
        let mut ecu = FirmwareLoop::new(q.blob.bytes()).unwrap();
        let obs = Obs {
            speed_mps: 14.0,
            // Below 1 m/s: the state is held fixed, and the firmware's
            // GapStuck rule refuses a fixed gap while closing faster.
            rel_speed_mps: -0.75,
            gap_m: 22.5,
            time_gap_s: 1.5,
        };
        for _ in 0..20 {
            let a = ecu.command(&obs, 0.0).unwrap();
            assert!((a - policy.act(&obs.to_array())).abs() < 0.005);
        }
    }

    #[test]
    fn missing_files_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("o");
        let ev = events(dir.path());
        let err = format!(
            "{:#}",
            export_to(Path::new("/no/actor.onnx"), &ev, &out).unwrap_err()
        );
        assert!(err.contains("/no/actor.onnx"), "{err}");
        assert!(!dir.path().join("o/policy.hwp").exists());
    }
}
