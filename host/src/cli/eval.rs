//! `headway eval --policy PATH --events FILE --time-gap T --out DIR`: follow
//! every event's leader with a policy (spec §1 update, from the event's
//! first gap and follower speed) and write `DIR/eval.json`: collisions
//! (a gap `S ≤ 0` at any sample, counted, never clamped), the smallest gap
//! and TTC, mean |jerk|, mean time gap, and one row per event, with
//! [`RunInfo`]. All events are stepped in lockstep, one batch per step.

use std::path::PathBuf;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use super::policy_file::{self, PolicyInfo};
use super::simulate::{parse_time_gap, IdmSet};
use super::DataArg;
use crate::leaders::events::read_events;
use crate::leaders::Event;
use crate::models::CarFollowingModel;
use crate::output::{OutDir, RunInfo};
use crate::reward::ttc;
use crate::sim::platoon::{simulate_events, EventRun};

/// Flags of `headway eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// `idm`, an actor.json (float policy), a .hwp blob (firmware controller) or an .onnx actor.
    #[arg(long, value_name = "PATH")]
    pub policy: String,
    /// IDM parameter set when `--policy idm`.
    #[arg(long = "idm-set", value_enum, default_value = "spec")]
    pub idm_set: IdmSet,
    /// Events CSV in the test-set format (default: the 403 test events in the data folder).
    #[arg(long, value_name = "FILE")]
    pub events: Option<PathBuf>,
    /// Desired time gap T, s.
    #[arg(long = "time-gap", value_name = "S", default_value_t = 1.5, value_parser = parse_time_gap, allow_negative_numbers = true)]
    pub time_gap: f64,
    /// Data folder (for the default events file).
    #[command(flatten)]
    pub data: DataArg,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Settings of the metrics.
///
/// ```
/// assert_eq!(host::cli::eval::EvalConfig::default().time_gap_min_speed_mps, 1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// The time gap `S / v` is averaged over samples with `v` above this,
    /// m/s \[choice]: near standstill `S / v` is unbounded and says nothing
    /// about the headway kept.
    pub time_gap_min_speed_mps: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            time_gap_min_speed_mps: 1.0,
        }
    }
}

/// One event's metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventEval {
    /// Event id.
    pub event: String,
    /// Samples followed (fewer than the event's if it collided).
    pub steps: usize,
    /// Time of the first sample with `S ≤ 0`, s.
    pub collision_t_s: Option<f64>,
    /// Smallest gap, m.
    pub min_gap_m: f64,
    /// Smallest TTC while closing in, s (`None`: never closing in).
    pub min_ttc_s: Option<f64>,
    /// Mean |jerk| `|a_t - a_{t-1}| / ΔT`, m/s³ (the first step from the
    /// event's initial acceleration 0, spec §2).
    pub mean_abs_jerk: f64,
    /// Mean time gap `S / v` over samples with `v` above the threshold, s.
    pub mean_time_gap_s: Option<f64>,
}

/// `eval.json` without its provenance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// The policy run.
    pub policy: PolicyInfo,
    /// Desired time gap T, s.
    pub time_gap_s: f64,
    /// Events followed.
    pub events: usize,
    /// Events with a collision (gap ≤ 0).
    pub collisions: usize,
    /// Smallest gap over all events, m.
    pub min_gap_m: f64,
    /// Smallest TTC over all events, s.
    pub min_ttc_s: Option<f64>,
    /// Mean |jerk| over all steps of all events, m/s³.
    pub mean_abs_jerk: f64,
    /// Mean time gap over all qualifying samples, s.
    pub mean_time_gap_s: Option<f64>,
    /// Per event.
    pub per_event: Vec<EventEval>,
}

/// What `eval.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalReport {
    /// Provenance.
    pub run: RunInfo,
    /// The metrics.
    #[serde(flatten)]
    pub summary: EvalSummary,
}

/// Metrics of one followed event.
///
/// ```
/// use host::sim::platoon::EventRun;
/// let run = EventRun { event_id: "1".into(), dt: 0.1, time_gap_s: 1.5,
///     speed_mps: vec![10.0, 10.1, 10.1], accel_mps2: vec![0.0, 1.0, 0.0],
///     gap_m: vec![20.0, 19.0, 18.0], rel_speed_mps: vec![-1.0, -1.0, -1.0],
///     leader_speed_mps: vec![9.0, 9.1, 9.1], collision_step: None };
/// let e = host::cli::eval::event_eval(&run, &Default::default());
/// assert_eq!(e.min_gap_m, 18.0);
/// assert!((e.mean_abs_jerk - 10.0).abs() < 1e-9); // |1-0|/0.1 and |0-1|/0.1
/// assert!((e.min_ttc_s.unwrap() - 18.0).abs() < 1e-9);
/// ```
pub fn event_eval(run: &EventRun, cfg: &EvalConfig) -> EventEval {
    let (jerk_sum, jerk_n) = jerk_sum(run);
    let mut min_ttc = f64::INFINITY;
    let (mut tg_sum, mut tg_n) = (0.0, 0usize);
    for i in 0..run.len() {
        min_ttc = min_ttc.min(ttc(run.gap_m[i], run.speed_mps[i], run.leader_speed_mps[i]));
        if run.speed_mps[i] > cfg.time_gap_min_speed_mps {
            tg_sum += run.gap_m[i] / run.speed_mps[i];
            tg_n += 1;
        }
    }
    EventEval {
        event: run.event_id.clone(),
        steps: run.len(),
        collision_t_s: run.collision_step.map(|s| s as f64 * run.dt),
        min_gap_m: run.gap_m.iter().copied().fold(f64::INFINITY, f64::min),
        min_ttc_s: min_ttc.is_finite().then_some(min_ttc),
        mean_abs_jerk: if jerk_n > 0 {
            jerk_sum / jerk_n as f64
        } else {
            0.0
        },
        mean_time_gap_s: (tg_n > 0).then(|| tg_sum / tg_n as f64),
    }
}

fn jerk_sum(run: &EventRun) -> (f64, usize) {
    let a = &run.accel_mps2;
    let s = a
        .windows(2)
        .map(|w| (w[1] - w[0]).abs() / run.dt)
        .sum::<f64>();
    (s, a.len().saturating_sub(1))
}

/// Follow every event with `model` at time gap `time_gap_s` and measure.
pub fn evaluate(
    model: &mut dyn CarFollowingModel,
    policy: PolicyInfo,
    events: &[Event],
    time_gap_s: f64,
    cfg: &EvalConfig,
) -> Result<EvalSummary> {
    anyhow::ensure!(!events.is_empty(), "no events to follow");
    let runs = simulate_events(model, events, time_gap_s)?;
    Ok(summarise(policy, &runs, time_gap_s, cfg))
}

/// The metrics of already simulated runs.
pub fn summarise(
    policy: PolicyInfo,
    runs: &[EventRun],
    time_gap_s: f64,
    cfg: &EvalConfig,
) -> EvalSummary {
    let per_event: Vec<EventEval> = runs.iter().map(|r| event_eval(r, cfg)).collect();
    let (mut js, mut jn) = (0.0, 0usize);
    let (mut ts, mut tn) = (0.0, 0usize);
    for r in runs {
        let (s, n) = jerk_sum(r);
        js += s;
        jn += n;
        for (g, v) in r.gap_m.iter().zip(&r.speed_mps) {
            if *v > cfg.time_gap_min_speed_mps {
                ts += g / v;
                tn += 1;
            }
        }
    }
    EvalSummary {
        policy,
        time_gap_s,
        events: runs.len(),
        collisions: per_event
            .iter()
            .filter(|e| e.collision_t_s.is_some())
            .count(),
        min_gap_m: per_event
            .iter()
            .map(|e| e.min_gap_m)
            .fold(f64::INFINITY, f64::min),
        min_ttc_s: per_event
            .iter()
            .filter_map(|e| e.min_ttc_s)
            .min_by(f64::total_cmp),
        mean_abs_jerk: if jn > 0 { js / jn as f64 } else { 0.0 },
        mean_time_gap_s: (tn > 0).then(|| ts / tn as f64),
        per_event,
    }
}

/// Run `headway eval`.
pub fn run(args: &Args) -> Result<()> {
    let path = match &args.events {
        Some(p) => p.clone(),
        None => crate::data_dir::test_events(&args.data.resolve()?),
    };
    let events = read_events(&path)?;
    let policy = policy_file::load(&args.policy, args.idm_set)?;
    let cfg = EvalConfig::default();
    let mut model = policy.model()?;
    let summary = evaluate(model.as_mut(), policy.info(), &events, args.time_gap, &cfg)
        .with_context(|| format!("evaluating {} on {}", args.policy, path.display()))?;
    let config = serde_json::json!({
        "policy": summary.policy, "events_file": path.display().to_string(),
        "time_gap_s": args.time_gap, "eval": cfg,
    });
    let report = EvalReport {
        run: RunInfo::new("eval", None, config),
        summary,
    };
    let out = OutDir::create(&args.out)?;
    out.write_json("eval.json", &report)?;
    let s = &report.summary;
    println!(
        "{} events, T = {} s: {} collisions, min gap {:.2} m, min TTC {}, mean |jerk| {:.3} m/s³, mean time gap {} -> {}",
        s.events,
        s.time_gap_s,
        s.collisions,
        s.min_gap_m,
        s.min_ttc_s.map_or("–".into(), |t| format!("{t:.2} s")),
        s.mean_abs_jerk,
        s.mean_time_gap_s.map_or("–".into(), |t| format!("{t:.2} s")),
        out.join("eval.json").display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(id: &str, gap0: f64, v0: f64, vl: Vec<f64>) -> Event {
        let n = vl.len();
        Event {
            id: id.into(),
            dt: 0.1,
            gap_m: vec![gap0; n],
            follower_speed_mps: vec![v0; n],
            relative_speed_mps: vl.iter().map(|l| l - v0).collect(),
            leader_speed_mps: vl,
        }
    }

    /// Never brakes.
    struct Blind;
    impl CarFollowingModel for Blind {
        fn name(&self) -> &str {
            "blind"
        }
        fn accelerations(&mut self, _: &crate::models::BatchInputs<'_>, out: &mut [f64]) {
            out.fill(1.0);
        }
    }

    #[test]
    fn collisions_are_counted_and_idm_is_safe() {
        let stop: Vec<f64> = (0..200).map(|i| (15.0 - 0.2 * i as f64).max(0.0)).collect();
        let events = vec![
            event("a", 20.0, 15.0, stop),
            event("b", 30.0, 10.0, vec![10.0; 100]),
        ];
        let info = PolicyInfo {
            kind: "x".into(),
            path: None,
            detail: serde_json::Value::Null,
        };
        let cfg = EvalConfig::default();
        let s = evaluate(&mut Blind, info.clone(), &events, 1.5, &cfg).unwrap();
        assert_eq!(s.collisions, 2, "{:?}", s.per_event);
        assert!(s.min_gap_m <= 0.0);
        let p = policy_file::load("idm", IdmSet::Spec).unwrap();
        let s = evaluate(p.model().unwrap().as_mut(), p.info(), &events, 1.5, &cfg).unwrap();
        assert_eq!(s.collisions, 0);
        assert!(s.min_gap_m > 0.0 && s.min_ttc_s.unwrap() > 0.0);
        assert_eq!(s.per_event.len(), 2);
        assert_eq!(s.per_event[1].steps, 100);
        assert!(s.mean_time_gap_s.unwrap() > 1.0);
    }

    #[test]
    fn eval_writes_json_with_the_required_fields() {
        let dir = tempfile::tempdir().unwrap();
        let ev = dir.path().join("events.csv");
        let mut csv = String::from(
            "event,step,t_s,gap_m,follower_speed_mps,relative_speed_mps,leader_speed_mps\n",
        );
        for i in 0..50 {
            csv.push_str(&format!("1,{i},{:.1},20,10,0,10\n", i as f64 * 0.1));
        }
        std::fs::write(&ev, csv).unwrap();
        let out = dir.path().join("out");
        let args: Args = crate::cli::parse_flags(&[
            "--policy",
            "idm",
            "--events",
            ev.to_str().unwrap(),
            "--time-gap",
            "2.0",
            "--out",
            out.to_str().unwrap(),
        ])
        .unwrap();
        run(&args).unwrap();
        let j: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("eval.json")).unwrap()).unwrap();
        for k in [
            "events",
            "collisions",
            "min_gap_m",
            "min_ttc_s",
            "mean_abs_jerk",
            "mean_time_gap_s",
            "per_event",
            "run",
        ] {
            assert!(j.get(k).is_some(), "missing {k}");
        }
        assert_eq!(j["events"], 1);
        assert_eq!(j["time_gap_s"], 2.0);
        assert!(crate::cli::parse_flags::<Args>(&[
            "--policy",
            "idm",
            "--time-gap",
            "-1",
            "--out",
            "x"
        ])
        .is_err());
    }
}
