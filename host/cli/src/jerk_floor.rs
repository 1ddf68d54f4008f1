//! `headway jerk-floor [--events FILE] [--time-gaps T,...] --out DIR`: the
//! lowest jerk a string-stable follower that holds `S0 + vT` can have
//! behind the events' leaders, in RMS (§9.8) and in mean |jerk| without
//! overshoot (§9.9), against the reference law's and IDM's (see
//! [`headway_report::commands::jerk_floor`]).

use std::path::PathBuf;

use anyhow::Result;

use crate::flags::{parse_time_gap, DataArg};
use headway_report::commands::jerk_floor::{jerk_floor_to, summary_text};

/// Flags of `headway jerk-floor`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Events CSV in the test-set format (default: the 403 test events in the data folder).
    #[arg(long, value_name = "FILE")]
    pub events: Option<PathBuf>,
    /// Desired time gaps T, s.
    #[arg(long = "time-gaps", value_name = "S,...", value_delimiter = ',', default_values_t = [1.0, 1.5, 2.0], value_parser = parse_time_gap)]
    pub time_gaps: Vec<f64>,
    /// Data folder (for the default events file).
    #[command(flatten)]
    pub data: DataArg,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Run `headway jerk-floor`.
pub fn run(args: &Args) -> Result<()> {
    let path = args.data.events_or_test_events(args.events.as_ref())?;
    let report = jerk_floor_to(&path, &args.time_gaps, &args.out)?;
    print!("{}", summary_text(&report));
    println!("wrote {}", args.out.join("jerk_floor.json").display());
    Ok(())
}
