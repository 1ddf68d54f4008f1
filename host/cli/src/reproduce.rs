//! `headway reproduce`: every experiment of the paper end to end, side by
//! side with its numbers (see [`headway_report::commands::reproduce`]).

use std::path::PathBuf;

use anyhow::Result;

use crate::flags::DataArg;
use headway_report::commands::reproduce::results::{write_readme_block, write_results, Provenance};
use headway_report::commands::reproduce::{reproduce_to, Merged, PlanRequest};

/// Default folder of the shipped policy (`actor.json`, `policy.hwp`).
pub const DEFAULT_POLICY_DIR: &str = headway_report::commands::reproduce::plan::DEFAULT_POLICY_DIR;

/// The flags that define a plan (shared by `reproduce` and `sweep plan`).
#[derive(Debug, Clone, clap::Args)]
pub struct PlanArgs {
    /// Seeds per scenario (seeds 1..=N; each its own OU leader and platoon draw).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub seeds: u64,
    /// Quick protocol for tests: 2 seeds, 30 followers, 120 of the test events
    /// (the OU leader keeps its 900 s: every speed level must be visited).
    #[arg(long)]
    pub quick: bool,
    /// Followers per platoon instead of the protocol's (100, quick 30): for tests and small machines.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(2..=10_000))]
    pub followers: Option<u64>,
    /// Plan only the jobs whose id contains one of these comma-separated words
    /// (e.g. `T1.5,fuel-idm`); the report marks the rest as not run.
    #[arg(long, value_name = "WORD,...", value_delimiter = ',')]
    pub only: Vec<String>,
    /// Folder of the policy: `actor.json` (float TD3) and `policy.hwp` (firmware)
    /// [default: policies/td3-i80 of the workspace]; a missing folder is an
    /// error, a missing file skips the parts that need it.
    #[arg(long = "policy-dir", value_name = "DIR")]
    pub policy_dir: Option<PathBuf>,
    /// Data folder (for the fuel comparison on the NGSIM test events).
    #[command(flatten)]
    pub data: DataArg,
}

impl PlanArgs {
    /// The plan these flags ask for.
    pub fn request(&self) -> anyhow::Result<PlanRequest> {
        Ok(PlanRequest {
            seeds: self.seeds,
            quick: self.quick,
            followers: self.followers,
            only: self.only.clone(),
            policy_dir: headway_report::commands::reproduce::plan::policy_dir(
                self.policy_dir.as_deref(),
            )?,
            data: self.data.data.clone(),
        })
    }
}

/// Flags of `headway reproduce`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder (created if missing): report.md, report.json, figures, plan and per-job results.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The protocol, the policy and the data.
    #[command(flatten)]
    pub plan: PlanArgs,
    /// Also publish the report to FILE (such as docs/results.md) with the
    /// command, date and machine, its figures copied into figures/reproduce/ beside it.
    #[arg(long, value_name = "FILE")]
    pub results: Option<PathBuf>,
    /// Also rewrite the results block of FILE (such as README.md): the lines
    /// between its `<!-- results: begin ... -->` and `<!-- results: end -->` markers.
    #[arg(long, value_name = "FILE")]
    pub readme: Option<PathBuf>,
}

/// Run `headway reproduce`.
pub fn run(args: &Args) -> Result<()> {
    let merged = reproduce_to(&args.plan.request()?, &args.out)?;
    print_summary(&merged, &args.out);
    if let Some(file) = &args.results {
        // The program by its name, not the path it was started from.
        let command = std::iter::once("headway".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" ");
        write_results(&merged, &args.out, file, &Provenance::here(&command))?;
        println!("reproduce: results published to {}", file.display());
    }
    if let Some(readme) = &args.readme {
        write_readme_block(&merged, readme)?;
        println!("reproduce: results block of {} rewritten", readme.display());
    }
    Ok(())
}

/// The table's head and where the report is.
pub fn print_summary(merged: &Merged, out: &std::path::Path) {
    let md = merged.report.to_markdown();
    println!("{}", md.lines().take(60).collect::<Vec<_>>().join("\n"));
    if let Some(t) = merged.timing.total_wall_s {
        println!("reproduce: {} jobs in {t:.1} s", merged.timing.jobs.len());
    }
    println!("reproduce: report in {}", out.join("report.md").display());
}
