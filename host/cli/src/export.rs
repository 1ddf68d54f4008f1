//! `headway export`: an ONNX actor to the firmware's `.hwp` policy blob
//! with its quantisation report (see [`headway_report::commands::export`]).

use std::path::PathBuf;

use anyhow::Result;

use crate::flags::DataArg;
use headway_report::commands::export::export_with;

/// Flags of `headway export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The ONNX actor (input `float[N, 4]`: v, Δv, S, T; output `float[N, 1]`: m/s²).
    #[arg(long, value_name = "FILE")]
    pub onnx: PathBuf,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Events CSV in the test-set format: calibration states and closed-loop
    /// runs (default: ngsim-i80/zhu2020-test/events.csv in the data folder).
    #[arg(long, value_name = "FILE")]
    pub events: Option<PathBuf>,
    /// Data folder (for the default events).
    #[command(flatten)]
    pub data: DataArg,
    /// The actor's training config (TOML): its `env.time_gaps_s` becomes
    /// the blob's validated time-gap range, which the ECU enforces
    /// (default: `td3.toml` beside the ONNX file, else the defaults of
    /// `configs/td3.toml`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The command lag to write into the blob, a `command_lag.toml` of
    /// `headway command-lag` (default: the one beside the ONNX file, if
    /// any; none otherwise).
    #[arg(long = "command-lag", value_name = "FILE")]
    pub command_lag: Option<PathBuf>,
}

/// Run `headway export`.
pub fn run(args: &Args) -> Result<()> {
    let events = args.data.events_or_test_events(args.events.as_ref())?;
    let report = export_with(
        &args.onnx,
        &events,
        args.config.as_deref(),
        args.command_lag.as_deref(),
        &args.out,
    )?;
    let r = &report;
    let o = &r.open_loop;
    println!(
        "open-loop |a_fixed - a_float| over {} states: max {:.5} m/s², mean {:.6} m/s² (goal {} m/s²: {})",
        o.all.states,
        o.all.max_abs_err_mps2,
        o.all.mean_abs_err_mps2,
        o.goal_max_abs_err_mps2,
        if o.goal_met { "met" } else { "NOT met" }
    );
    if let Some(c) = &r.closed_loop {
        println!(
            "closed loop over {} episodes (envelope off): max |Δv| {:.4} m/s, max |ΔS| {:.4} m; collisions float {}, firmware {}",
            c.episodes, c.max_speed_diff_mps, c.max_gap_diff_m, c.collisions_float, c.collisions_fixed
        );
    }
    println!("wrote {} (PolicyId {})", args.out.display(), r.policy_id);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_onnx_and_out_flags_are_required() {
        let e = crate::flags::parse_flags::<Args>(&["--out", "x"]).unwrap_err();
        assert!(e.to_string().contains("--onnx"), "{e}");
        let e = crate::flags::parse_flags::<Args>(&["--onnx", "a.onnx"]).unwrap_err();
        assert!(e.to_string().contains("--out"), "{e}");
    }
}
