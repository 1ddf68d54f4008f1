//! `headway seeds`: one training recipe over several seeds, as jobs for a
//! cluster scheduler (as `headway sweep` does for `reproduce`).
//!
//! - `headway seeds plan --config FILE --seeds 1-5 --steps N --out DIR`:
//!   one job per seed in `DIR/plan.jsonl`;
//! - `headway seeds run --plan DIR --shard I/N`: train the seeds with
//!   `index % N == I` into `DIR/seed-S/` and assess each validation pick
//!   (`DIR/seed-S/assessment.json`); a finished run is assessed, not retrained;
//! - `headway seeds merge DIR [--baseline OTHER]`: the seeds table,
//!   `DIR/seeds.md` and `DIR/seeds.json`, beside another sweep's (the ablation).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;

use crate::flags::{DataArg, ShardRunArgs};
use headway_report::commands::seeds::{merge, parse_seeds, plan_to, run_shard};

/// Flags of `headway seeds`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub step: Step,
}

/// The three steps.
#[derive(Debug, clap::Subcommand)]
pub enum Step {
    /// Write the plan: DIR/plan.json and one job per seed in DIR/plan.jsonl.
    Plan {
        /// The training recipe (TOML, as `headway train --config`).
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// Seeds: A-B or a comma list.
        #[arg(long, value_name = "SEEDS", default_value = "1-5")]
        seeds: String,
        /// Environment steps per seed.
        #[arg(long, value_name = "N")]
        steps: u64,
        /// Where the NGSIM data is.
        #[command(flatten)]
        data: DataArg,
        /// Output folder of the plan (and of the runs and the table).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Train and assess one shard of a plan.
    Run(ShardRunArgs),
    /// Merge every seed's assessment into seeds.md and seeds.json.
    Merge {
        /// Folder written by `seeds plan` and filled by `seeds run`.
        dir: PathBuf,
        /// Another sweep's folder, shown beside this one (the ablation).
        #[arg(long, value_name = "DIR")]
        baseline: Option<PathBuf>,
    },
}

/// Run `headway seeds`.
pub fn run(args: &Args) -> Result<()> {
    match &args.step {
        Step::Plan {
            config,
            seeds,
            steps,
            data,
            out,
        } => {
            let seeds = parse_seeds(seeds).map_err(anyhow::Error::msg)?;
            let (_, jobs) = plan_to(config, &seeds, *steps, data.data.clone(), out)?;
            println!(
                "seeds: {} jobs in {}",
                jobs.len(),
                out.join("plan.jsonl").display()
            );
        }
        Step::Run(ShardRunArgs { plan, shard }) => {
            let t0 = Instant::now();
            let rows = run_shard(plan, *shard)?;
            for r in &rows {
                println!(
                    "seeds: seed {}: {}",
                    r.seed,
                    if r.meets_all {
                        "meets every line"
                    } else {
                        "does not meet every line"
                    }
                );
            }
            println!(
                "seeds: shard {}/{}: {} seed(s) in {:.1} s",
                shard.index,
                shard.count,
                rows.len(),
                t0.elapsed().as_secs_f64()
            );
        }
        Step::Merge { dir, baseline } => {
            let t = merge(dir, baseline.as_deref())?;
            println!(
                "seeds: {} of {} seeds meet every line -> {}",
                t.seeds_meeting_all,
                t.rows.len(),
                dir.join("seeds.md").display()
            );
        }
    }
    Ok(())
}
