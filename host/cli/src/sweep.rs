//! `headway sweep`: the jobs of `reproduce` for a cluster scheduler.
//!
//! - `headway sweep plan --out DIR [--seeds N] [--quick] [--policy-dir D]`:
//!   one job per scenario and seed (and per fuel run) in `DIR/plan.jsonl`;
//! - `headway sweep run --plan DIR --shard I/N`: the jobs with
//!   `index % N == I` (a Slurm array task runs
//!   `--shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT`), results in
//!   `DIR/results/`;
//! - `headway sweep merge DIR`: the same report as `reproduce` (the same
//!   code: `reproduce` is plan + run all + merge).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;

use crate::flags::ShardRunArgs;
use crate::reproduce::{print_summary, PlanArgs};
use headway_io::output::OutDir;
use headway_report::commands::reproduce::{jobs, merge, Plan};

/// Flags of `headway sweep`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub step: Step,
}

/// The three steps.
#[derive(Debug, clap::Subcommand)]
pub enum Step {
    /// Write the plan: DIR/plan.json and one job per line in DIR/plan.jsonl.
    Plan {
        /// Output folder of the plan (and later of the results and the report).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The protocol, the policy and the data.
        #[command(flatten)]
        plan: PlanArgs,
    },
    /// Run one shard of a plan.
    Run(ShardRunArgs),
    /// Merge every shard's results into report.md and report.json.
    Merge {
        /// Folder written by `sweep plan` and filled by `sweep run`.
        dir: PathBuf,
    },
}

/// Run `headway sweep`.
pub fn run(args: &Args) -> Result<()> {
    match &args.step {
        Step::Plan { out, plan } => {
            let o = OutDir::create(out)?;
            let p = Plan::new(&plan.request()?)?;
            p.write(&o)?;
            println!(
                "sweep: {} jobs in {} ({} skipped part(s))",
                p.jobs.len(),
                o.join("plan.jsonl").display(),
                p.header.skipped.len()
            );
            for s in &p.header.skipped {
                println!("  skipped: {s}");
            }
        }
        Step::Run(ShardRunArgs { plan, shard }) => {
            let t0 = Instant::now();
            let o = OutDir::create(plan)?;
            let p = Plan::read(plan)?;
            let done = jobs::run_shard(&p, *shard, &o)?;
            println!(
                "sweep: shard {}/{}: {} of {} jobs in {:.1} s",
                shard.index,
                shard.count,
                done.len(),
                p.jobs.len(),
                t0.elapsed().as_secs_f64()
            );
        }
        Step::Merge { dir } => {
            let merged = merge(dir)?;
            print_summary(&merged, dir);
        }
    }
    Ok(())
}
