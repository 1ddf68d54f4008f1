//! `headway law-search [--samples N] [--seed S] [--selection FILE] [--events FILE] --out DIR`:
//! the smoothest law of the reference law's wider family that meets every
//! line of `characterize`, chosen on the validation events and measured on
//! the test events (see [`headway_report::commands::law_search`]).

use std::path::PathBuf;

use anyhow::Result;

use crate::flags::{parse_time_gap, DataArg};
use headway_io::data_dir::Split;
use headway_report::commands::law_search::{law_search_to, summary_text};
use headway_sim::law_search::LawSearchConfig;

/// Flags of `headway law-search`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Laws drawn besides the law's defaults.
    #[arg(long, default_value_t = 2000)]
    pub samples: usize,
    /// Seed of the draws.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Desired time gaps T, s.
    #[arg(long = "time-gaps", value_name = "S,...", value_delimiter = ',', default_values_t = [1.0, 1.5, 2.0], value_parser = parse_time_gap)]
    pub time_gaps: Vec<f64>,
    /// Events the picks are chosen on (default: the validation events of split seed 1).
    #[arg(long, value_name = "FILE")]
    pub selection: Option<PathBuf>,
    /// Events the picks are measured on (default: the 403 test events).
    #[arg(long, value_name = "FILE")]
    pub events: Option<PathBuf>,
    /// Data folder (for the default events files).
    #[command(flatten)]
    pub data: DataArg,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Run `headway law-search`.
pub fn run(args: &Args) -> Result<()> {
    let selection = match &args.selection {
        Some(p) => p.clone(),
        None => Split::of(&args.data.resolve()?, 1).validation,
    };
    let test = args.data.events_or_test_events(args.events.as_ref())?;
    let cfg = LawSearchConfig {
        samples: args.samples,
        seed: args.seed,
        time_gaps_s: args.time_gaps.clone(),
        ..LawSearchConfig::default()
    };
    let report = law_search_to(&selection, &test, &cfg, &args.out)?;
    print!("{}", summary_text(&report));
    println!("wrote {}", args.out.join("law_search.json").display());
    Ok(())
}
