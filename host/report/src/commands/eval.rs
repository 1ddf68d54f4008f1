//! `headway eval --policy PATH --events FILE --time-gap T --out DIR`: follow
//! every event's leader with a policy (`docs/science.md` §1 update, from the event's
//! first gap and follower speed) and write `DIR/eval.json`: collisions
//! (a gap `S ≤ 0` at any sample, counted, never clamped), the smallest gap
//! and TTC, mean |jerk|, mean time gap, and one row per event, with
//! [`RunInfo`]. All events are stepped in lockstep, one batch per step.

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use super::policy_file::PolicyFile;
use headway_io::events::read_events;
use headway_io::output::{OutDir, RunInfo};
use headway_sim::eval::{evaluate, EvalConfig, EvalSummary};

/// What `eval.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalReport {
    /// Provenance.
    pub run: RunInfo,
    /// The metrics.
    #[serde(flatten)]
    pub summary: EvalSummary,
}

/// Follow every event of `events_file` with `policy` at time gap
/// `time_gap_s` and write `out/eval.json` (errors name the policy and the file).
pub fn eval_to(
    policy: &PolicyFile,
    policy_name: &str,
    events_file: &Path,
    time_gap_s: f64,
    out: &Path,
) -> Result<EvalReport> {
    policy.check_time_gap(time_gap_s)?;
    let events = read_events(events_file)?;
    let cfg = EvalConfig::default();
    let mut model = policy.model()?;
    let summary = evaluate(model.as_mut(), policy.info(), &events, time_gap_s, &cfg)
        .with_context(|| format!("evaluating {policy_name} on {}", events_file.display()))?;
    let config = serde_json::json!({
        "policy": summary.policy, "events_file": events_file.display().to_string(),
        "time_gap_s": time_gap_s, "eval": cfg,
    });
    let report = EvalReport {
        run: RunInfo::new("eval", None, config),
        summary,
    };
    OutDir::create(out)?.write_json("eval.json", &report)?;
    Ok(report)
}
