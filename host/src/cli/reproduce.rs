//! `headway reproduce`: the paper's experiments end to end, side by side
//! with its numbers (spec §5-§8), written as `report.md` + `report.json`
//! with figures.
//!
//! What runs now: the human-driver (IDM) half of the protocol, the
//! fundamental diagrams of all-IDM platoons behind seeded OU leaders for
//! T = 1.0, 1.5, 2.0 s over N seeds (the paper's "RL 0 %" scenario is the
//! T = 1.5 s one), and the fuel analysis of IDM on the 403 test events
//! (with the `seed_literal` units and the second IDM parameter set as a
//! sensitivity block). Rows and trends that need the trained TD3 policy
//! are listed with `mean: null` and the reason, never filled by hand.
//!
//! Every (scenario, seed) run is independent and runs in parallel on the
//! available cores; seed `s` draws the OU leader, the initial gaps and the
//! candidate shuffle of the FD from `s`, so a run is reproducible alone.

use std::path::PathBuf;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::simulate::{IdmSet, ModelArgs, ModelKind};
use super::DataArg;
use crate::fd::{estimate, FdConfig, FdResult};
use crate::fuel::{BinConfig, BinTable, Units, VtCpfmParams};
use crate::leaders::ou::{self, OuConfig};
use crate::output::{OutDir, RunInfo};
use crate::plot::{flow_density_diagram, xy_chart, ChartSpec, FdSeries, Series};
use crate::report::{paper, stats, Report, Row, Trend};
use crate::sim::platoon::{simulate, PlatoonConfig};

/// Flags of `headway reproduce`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder (created if missing): report.md, report.json, figures, per-run files.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Seeds per scenario (seeds 1..=N; each its own OU leader and platoon draw).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub seeds: u64,
    /// Quick protocol for tests: 2 seeds, 50 followers (the OU leader keeps its 900 s: every speed level must be visited).
    #[arg(long)]
    pub quick: bool,
    /// Data folder (for the fuel comparison on the NGSIM test events).
    #[command(flatten)]
    pub data: DataArg,
}

/// The size of the protocol (spec §5: 100 followers, a 900 s leader).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Protocol {
    /// Seeds of every scenario.
    pub seeds: Vec<u64>,
    /// Followers behind the leader.
    pub followers: usize,
    /// OU leader duration, s.
    pub duration_s: f64,
    /// Time gaps of the single-T scenarios, s.
    pub time_gaps_s: Vec<f64>,
    /// Time gap of the fuel comparison, s (spec §7).
    pub fuel_time_gap_s: f64,
}

impl Protocol {
    /// The protocol named by the flags.
    pub fn from_args(args: &Args) -> Self {
        let (seeds, followers, duration_s) = if args.quick {
            (2, 50, 900.0)
        } else {
            (args.seeds, 100, 900.0)
        };
        Self {
            seeds: (1..=seeds).collect(),
            followers,
            duration_s,
            time_gaps_s: vec![1.0, 1.5, 2.0],
            fuel_time_gap_s: 1.5,
        }
    }
}

/// One platoon run's FD outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FdRun {
    /// Scenario name.
    pub scenario: String,
    /// Time gap of the followers, s.
    pub time_gap_s: f64,
    /// Seed of the run.
    pub seed: u64,
    /// Capacity, veh/h.
    pub capacity_veh_h: f64,
    /// Optimal density, veh/km.
    pub optimal_density_veh_km: f64,
    /// FD points `(speed km/h, density veh/km, flow veh/h)`.
    pub points: Vec<(f64, f64, f64)>,
    /// Followers that collided.
    pub collisions: usize,
}

fn idm(time_gap: f64, set: IdmSet) -> ModelArgs {
    ModelArgs {
        model: ModelKind::Idm,
        time_gap,
        idm_set: set,
    }
}

fn scenario_name(t: f64) -> String {
    format!("IDM T = {t:.1} s")
}

/// Simulate one all-IDM platoon behind the OU leader of `seed` and measure
/// its FD; returns the trajectories too when `keep` is set (for figures).
fn fd_run(
    p: &Protocol,
    fd_cfg: &FdConfig,
    time_gap: f64,
    seed: u64,
) -> Result<(FdRun, FdResult, crate::sim::trajectory::Trajectories)> {
    let ou_cfg = OuConfig {
        total_s: p.duration_s,
        ..OuConfig::default()
    };
    let leader = ou::generate(&ou_cfg, seed).with_context(|| format!("OU leader, seed {seed}"))?;
    let platoon = PlatoonConfig::uniform(p.followers, time_gap, seed);
    let mut model = idm(time_gap, IdmSet::Spec).build()?;
    let sim = simulate(&platoon, &leader.leader, &mut [model.as_mut()])
        .with_context(|| format!("platoon T = {time_gap} s, seed {seed}"))?;
    let fd = estimate(&sim.trajectories, fd_cfg, seed)
        .with_context(|| format!("FD of T = {time_gap} s, seed {seed}"))?;
    let run = FdRun {
        scenario: scenario_name(time_gap),
        time_gap_s: time_gap,
        seed,
        capacity_veh_h: fd.capacity_veh_h,
        optimal_density_veh_km: fd.optimal_density_veh_km,
        points: fd
            .points
            .iter()
            .map(|q| (q.speed_kmh, q.density_veh_km, q.flow_veh_h))
            .collect(),
        collisions: sim.collisions.len(),
    };
    Ok((run, fd, sim.trajectories))
}

/// Mean FD point per target speed over seeds (speeds found in every seed
/// count equally; a speed missing in a seed is averaged over the rest).
fn mean_points(runs: &[&FdRun]) -> Vec<(f64, f64)> {
    let mut speeds: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.points.iter().map(|p| p.0))
        .collect();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    speeds
        .iter()
        .filter_map(|&v| {
            let pts: Vec<_> = runs
                .iter()
                .flat_map(|r| r.points.iter().filter(|p| p.0 == v))
                .collect();
            let k = stats::mean(&pts.iter().map(|p| p.1).collect::<Vec<_>>())?;
            let q = stats::mean(&pts.iter().map(|p| p.2).collect::<Vec<_>>())?;
            Some((k, q))
        })
        .collect()
}

/// The fuel tables of the sensitivity block.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FuelBlock {
    /// Events followed.
    pub events: usize,
    /// IDM (spec set), SI units.
    pub idm: super::fuel::FuelReport,
    /// IDM with the paper's literal VT-CPFM constants.
    pub idm_seed_literal: super::fuel::FuelReport,
    /// IDM with the second parameter set (a = 0.73, b = 1.67).
    pub idm_treiber2000: super::fuel::FuelReport,
}

fn fuel_block(args: &Args, p: &Protocol) -> Result<FuelBlock> {
    let data = args.data.resolve()?;
    let path = crate::data_dir::test_events(&data);
    let events = crate::leaders::events::read_events(&path)?;
    let bins = BinConfig::default();
    let si = VtCpfmParams::default();
    let literal = VtCpfmParams {
        units: Units::SeedLiteral,
        ..VtCpfmParams::default()
    };
    let one = |m: ModelArgs, fuel: &VtCpfmParams| {
        let config = serde_json::json!({ "model": m.config_json(), "events_file": path.display().to_string(), "fuel": fuel, "bins": bins });
        super::fuel::analyse(&m, &events, fuel, bins, config)
    };
    Ok(FuelBlock {
        events: events.len(),
        idm: one(idm(p.fuel_time_gap_s, IdmSet::Spec), &si)?,
        idm_seed_literal: one(idm(p.fuel_time_gap_s, IdmSet::Spec), &literal)?,
        idm_treiber2000: one(idm(p.fuel_time_gap_s, IdmSet::Treiber2000), &si)?,
    })
}

fn bin_series(
    name: &str,
    t: &BinTable,
    f: impl Fn(&crate::fuel::bins::Bin) -> Option<f64>,
) -> Series {
    let pts = t
        .bins
        .iter()
        .filter_map(|b| f(b).map(|y| ((b.lo_kmh + b.hi_kmh) / 2.0, y)))
        .collect();
    Series {
        style: crate::plot::SeriesStyle::LineAndPoints,
        ..Series::line(name, pts)
    }
}

const NEEDS_POLICY: &str = "needs the trained TD3 policy (issue 4)";

/// Run `headway reproduce`.
pub fn run(args: &Args) -> Result<()> {
    let p = Protocol::from_args(args);
    let fd_cfg = FdConfig::default();
    let out = OutDir::create(&args.out)?;
    let jobs: Vec<(f64, u64)> = p
        .time_gaps_s
        .iter()
        .flat_map(|&t| p.seeds.iter().map(move |&s| (t, s)))
        .collect();
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("reproduce {bar:30} {pos}/{len} runs [{elapsed}<{eta}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let runs: Vec<FdRun> = jobs
        .par_iter()
        .map(|&(t, s)| {
            let r = fd_run(&p, &fd_cfg, t, s).map(|(r, _, _)| r);
            bar.inc(1);
            bar.set_message(format!("T = {t} s seed {s}"));
            r
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();

    let mut rows = Vec::new();
    let mut figures = Vec::new();
    let mut skipped = Vec::new();
    let by_t = |t: f64| {
        runs.iter()
            .filter(move |r| r.time_gap_s == t)
            .collect::<Vec<_>>()
    };
    let caps = |t: f64| by_t(t).iter().map(|r| r.capacity_veh_h).collect::<Vec<_>>();
    let dens = |t: f64| {
        by_t(t)
            .iter()
            .map(|r| r.optimal_density_veh_km)
            .collect::<Vec<_>>()
    };
    for s in paper::SCENARIOS {
        let (d_name, c_name) = (
            format!("{}: optimal density", s.name),
            format!("{}: capacity", s.name),
        );
        if s.name == "RL 0 % (all IDM)" {
            rows.push(Row::measured(
                &d_name,
                "veh/km",
                Some(s.optimal_density_veh_km),
                &dens(1.5),
            ));
            rows.push(Row::measured(
                &c_name,
                "veh/h",
                Some(s.capacity_veh_h),
                &caps(1.5),
            ));
        } else {
            rows.push(Row::missing(
                &d_name,
                "veh/km",
                Some(s.optimal_density_veh_km),
                NEEDS_POLICY,
            ));
            rows.push(Row::missing(
                &c_name,
                "veh/h",
                Some(s.capacity_veh_h),
                NEEDS_POLICY,
            ));
        }
    }
    for &t in &p.time_gaps_s {
        rows.push(Row::measured(
            &format!("{}: capacity (no paper value)", scenario_name(t)),
            "veh/h",
            None,
            &caps(t),
        ));
    }
    let collisions: usize = runs.iter().map(|r| r.collisions).sum();

    // Trends of spec §8 (the RL ones need the policy); the IDM analogue of
    // "capacity falls as T rises" is checked as a sanity line.
    let mean_caps: Vec<Option<f64>> = p
        .time_gaps_s
        .iter()
        .map(|&t| stats::mean(&caps(t)))
        .collect();
    let falls = mean_caps
        .windows(2)
        .all(|w| matches!(w, [Some(a), Some(b)] if a > b));
    let evidence = p
        .time_gaps_s
        .iter()
        .zip(&mean_caps)
        .map(|(t, c)| format!("T {t}: {}", c.map_or("–".into(), |c| format!("{c:.0}"))))
        .collect::<Vec<_>>()
        .join(", ");
    let trends = vec![
        Trend::checked(
            "capacity falls as T rises (single T, all RL)",
            None,
            NEEDS_POLICY,
        ),
        Trend::checked(
            "T-mixture ordering: more short-T vehicles, more capacity",
            None,
            NEEDS_POLICY,
        ),
        Trend::checked("capacity rises with RL share", None, NEEDS_POLICY),
        Trend::checked(
            "fuel gain of RL over IDM larger above 50 km/h",
            None,
            NEEDS_POLICY,
        ),
        Trend::checked(
            "IDM (not a paper claim): capacity falls as T rises",
            Some(falls),
            &evidence,
        ),
    ];

    // Figures: the representative time-space diagram and the three FDs.
    let first = p.seeds[0];
    let (_, fd, tr) = fd_run(&p, &fd_cfg, 1.5, first)?;
    let rep = OutDir::create(out.join(&format!("runs/idm-T1.5-seed{first}")))?;
    for f in super::fd::write_plots(&rep, &tr, &fd, "1.5")? {
        if let Some(n) = f.file_name() {
            figures.push(format!("runs/idm-T1.5-seed{first}/{}", n.to_string_lossy()));
        }
    }
    let series: Vec<FdSeries> = p
        .time_gaps_s
        .iter()
        .map(|&t| FdSeries {
            name: format!("IDM, T = {t} s"),
            points: mean_points(&by_t(t)),
            fit: None,
        })
        .collect();
    let spec = ChartSpec::new(
        &format!(
            "Flow-density, all-IDM platoons (mean over {} seeds)",
            p.seeds.len()
        ),
        "density (veh/km)",
        "flow (veh/h)",
    );
    figures.extend(name_all(flow_density_diagram(
        &out,
        "fd_idm_time_gaps",
        &spec,
        &series,
    )?));

    let fuel = match fuel_block(args, &p) {
        Ok(f) => {
            let sets = [
                ("IDM (SI)", &f.idm),
                ("IDM, seed-literal units", &f.idm_seed_literal),
                ("IDM a=0.73 b=1.67", &f.idm_treiber2000),
            ];
            for (name, rep) in sets {
                for (lo, hi, agg) in [
                    (0.0, 50.0, &rep.model_vs_ngsim.below),
                    (50.0, 90.0, &rep.model_vs_ngsim.above),
                ] {
                    if let Some(x) = agg.pooled {
                        rows.push(Row::measured(
                            &format!(
                                "fuel {name} vs NGSIM followers, {lo:.0}-{hi:.0} km/h, pooled"
                            ),
                            "%",
                            None,
                            &[100.0 * x],
                        ));
                    }
                }
            }
            rows.push(Row::missing(
                "fuel gain RL vs IDM above 50 km/h",
                "%",
                Some(100.0 * paper::FUEL_GAIN_ABOVE_50),
                NEEDS_POLICY,
            ));
            rows.push(Row::missing(
                "fuel gain RL vs IDM below 50 km/h",
                "%",
                Some(100.0 * paper::FUEL_GAIN_BELOW_50),
                NEEDS_POLICY,
            ));
            let eff = [
                bin_series("IDM, T = 1.5 s", &f.idm.model, |b| b.km_per_l),
                bin_series("NGSIM followers", &f.idm.ngsim_follower, |b| b.km_per_l),
            ];
            let spec = ChartSpec::new(
                "Fuel efficiency per speed bin, 403 test events (VT-CPFM-1)",
                "ego speed (km/h, bin centre)",
                "fuel efficiency (km/L)",
            );
            figures.extend(name_all(xy_chart(&out, "fuel_efficiency", &spec, &eff)?));
            let share = [
                bin_series("IDM, T = 1.5 s", &f.idm.model, |b| {
                    b.share_accel_nonneg.map(|s| 100.0 * s)
                }),
                bin_series("NGSIM followers", &f.idm.ngsim_follower, |b| {
                    b.share_accel_nonneg.map(|s| 100.0 * s)
                }),
            ];
            let spec = ChartSpec::new(
                "Share of time with a ≥ 0 per speed bin, 403 test events",
                "ego speed (km/h, bin centre)",
                "time with a ≥ 0 (%)",
            );
            figures.extend(name_all(xy_chart(&out, "accel_share", &spec, &share)?));
            Some(f)
        }
        Err(e) => {
            skipped.push(format!("fuel comparison on the NGSIM test events: {e:#}"));
            None
        }
    };
    skipped.push(format!(
        "every RL scenario and the RL fuel comparison: {NEEDS_POLICY}"
    ));

    let config = serde_json::json!({
        "seeds": p.seeds, "protocol": p, "fd": fd_cfg, "ou": OuConfig { total_s: p.duration_s, ..OuConfig::default() },
        "idm": IdmSet::Spec.params(), "platoon_collisions": collisions,
    });
    let report = Report {
        run: RunInfo::new("reproduce", Some(first), config),
        rows,
        trends,
        skipped,
        figures,
    };
    out.write_json("runs.json", &runs)?;
    if let Some(f) = &fuel {
        out.write_json("fuel.json", f)?;
    }
    out.write_bytes("report.md", report.to_markdown().as_bytes())?;
    out.write_json("report.json", &report)?;
    println!(
        "{}",
        report
            .to_markdown()
            .lines()
            .take(40)
            .collect::<Vec<_>>()
            .join("\n")
    );
    println!("reproduce: report in {}", out.join("report.md").display());
    Ok(())
}

fn name_all(files: Vec<PathBuf>) -> Vec<String> {
    files
        .iter()
        .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect()
}
