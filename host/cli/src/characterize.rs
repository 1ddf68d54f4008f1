//! `headway characterize --policy P [--quick] --out DIR`: a controller's
//! steady state, approach, fast-leader and string stability on synthetic
//! leaders (`docs/science.md` §9), checked against the project's bounds
//! (see [`headway_report::commands::characterize`]).

use std::path::PathBuf;

use anyhow::{bail, Result};

use crate::flags::PolicyArgs;
use headway_report::commands::characterize::{
    characterize_to, failed_required_checks, read_config, summary_text, CharacterizeOptions,
};

/// Flags of `headway characterize`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The policy (and the IDM set of the IDM baseline).
    #[command(flatten)]
    pub policy: PolicyArgs,
    /// The reduced grid: steady speeds 5-25 m/s in steps of 5 and T = 1.0, 1.5, 2.0 s, two frequencies.
    #[arg(long)]
    pub quick: bool,
    /// A JSON file with any subset of the fields of `headway_sim::characterize::CharacterizeConfig` (the others keep their defaults; replaces --quick's grid).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Another run's characterize.json (e.g. the float policy when this is its blob): settled gaps, approaches and platoons compared row by row.
    #[arg(long, value_name = "JSON")]
    pub compare: Option<PathBuf>,
    /// Exit with an error when the steady-state, limit-cycle, string-stability (L2 or peak) or collision line of docs/science.md §9.7 fails.
    #[arg(long)]
    pub check: bool,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

impl Args {
    /// The library's options for these flags (reads `--config`).
    pub fn options(&self) -> Result<CharacterizeOptions> {
        let mut o = CharacterizeOptions::new(self.quick);
        if let Some(p) = &self.config {
            o.config = read_config(p)?;
            o.config_file = Some(p.clone());
        }
        o.idm_set = self.policy.idm_set;
        o.compare = self.compare.clone();
        Ok(o)
    }
}

/// Run `headway characterize`.
pub fn run(args: &Args) -> Result<()> {
    let opts = args.options()?;
    let policy = args.policy.load()?;
    let report = characterize_to(&policy, &args.policy.policy, &opts, &args.out)?;
    print!("{}", summary_text(&report));
    println!("wrote {}", args.out.join("characterize.json").display());
    if args.check {
        let failed = failed_required_checks(&report.result.checks);
        if !failed.is_empty() {
            bail!(
                "--check: {} line(s) of docs/science.md §9.7 do not hold: {}",
                failed.len(),
                failed.join("; ")
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_flags_and_files_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.json");
        std::fs::write(&bad, r#"{"steady": {"window_s": 900.0}}"#).unwrap();
        let out = dir.path().join("out");
        let args: Args = crate::flags::parse_flags(&[
            "--policy",
            "idm",
            "--config",
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .unwrap();
        let e = format!("{:#}", run(&args).unwrap_err());
        assert!(
            e.contains("bad.json") && e.contains("steady.window_s"),
            "{e}"
        );
        std::fs::write(&bad, r#"{"steady": {"speed": 3}}"#).unwrap();
        let e = format!("{:#}", run(&args).unwrap_err());
        assert!(e.contains("bad.json") && e.contains("speed"), "{e}");
        let args: Args =
            crate::flags::parse_flags(&["--policy", "nope.onnx", "--out", "x"]).unwrap();
        assert!(format!("{:#}", run(&args).unwrap_err()).contains("nope.onnx"));
        assert!(!out.exists(), "nothing written on a bad config");
    }
}
