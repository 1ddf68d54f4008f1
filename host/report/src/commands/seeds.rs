//! `headway seeds`: one training recipe over several seeds, as a sweep that
//! fits a cluster scheduler in the style of `headway sweep` (a job per
//! seed, run in shards, one merge), and the seeds table that says whether
//! the recipe works on every seed (`docs/science.md` §9.7).
//!
//! - [`plan_to`] writes `DIR/plan.json` (the recipe as parsed, the steps,
//!   the seeds) and `DIR/plan.jsonl` (one [`SeedJob`] a line);
//! - [`run_job`] trains one seed into `DIR/seed-S/` (a finished run is
//!   kept: its `training.json` is read, not redone) and writes its
//!   [`SeedRow`] to `DIR/seed-S/assessment.json` (IDM's baseline runs once
//!   per shard, [`idm_jerk`], into the shard's own [`idm_dir`]);
//! - [`merge`] reads every row and writes `DIR/seeds.md` and
//!   `DIR/seeds.json`, beside a baseline sweep's rows when given (the
//!   ablation).
//!
//! A seed is judged on the controller it would ship: the actor its
//! validation rule picked (`actor_best.json`) followed by the command lag
//! `headway command-lag` selects for it (`docs/science.md` §9.11,
//! `seed-S/assess/command_lag.toml`). Neither reads the test events: they
//! only measure the controller afterwards.

use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};

use super::characterize::{characterize_to, CharacterizeOptions};
use super::command_lag::{self, default_alphas, select_over_validated};
use super::eval::eval_to;
use super::models::IdmSet;
use super::policy_file::{load, PolicyFile};
use super::reproduce::Shard;
use super::train::{train, TrainOptions};
use headway_io::output::{OutDir, RunInfo};
use headway_rl::departures::{departures, Departure};
use headway_rl::td3::Td3Config;
use headway_sim::fd::{estimate, FdConfig};
use headway_sim::leaders::ou::{self, OuConfig};
use headway_sim::platoon::{simulate, PlatoonConfig};

/// The time gaps of the test-event lines of §9.7, s.
pub const TIME_GAPS_S: [f64; 3] = [1.0, 1.5, 2.0];

/// What `DIR/plan.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedsPlan {
    /// The recipe's file, as given.
    pub config_path: String,
    /// The recipe's text, every value written out when the file extends
    /// another ([`Td3Config::load_standalone`]); each seed trains on exactly this.
    pub config_text: String,
    /// The recipe as parsed (every value, defaults included).
    pub config: Td3Config,
    /// Its departures from the printed reward and the TD3 reference.
    pub departures: Vec<Departure>,
    /// Environment steps per seed.
    pub steps: u64,
    /// The seeds, one job each.
    pub seeds: Vec<u64>,
    /// The data folder (`None`: the default).
    pub data: Option<PathBuf>,
    /// Followers and seconds of the quick FD's platoon.
    pub fd_followers: usize,
    /// Seconds of the quick FD's OU leader.
    pub fd_duration_s: f64,
}

/// One line of `DIR/plan.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedJob {
    /// Its index in the plan (the shard rule reads it).
    pub index: usize,
    /// The training seed.
    pub seed: u64,
    /// The run's folder inside the plan's.
    pub run_dir: String,
}

/// Parse `--seeds`: `1-5` or `1,3,7`.
///
/// ```
/// use headway_report::commands::seeds::parse_seeds;
/// assert_eq!(parse_seeds("1-3"), Ok(vec![1, 2, 3]));
/// assert_eq!(parse_seeds("4,2"), Ok(vec![4, 2]));
/// assert!(parse_seeds("3-1").is_err() && parse_seeds("x").is_err() && parse_seeds("1,1").is_err());
/// ```
pub fn parse_seeds(s: &str) -> std::result::Result<Vec<u64>, String> {
    let bad = || format!("--seeds {s}: expected A-B or a comma list of distinct seeds, e.g. 1-5");
    let seeds: Vec<u64> = if let Some((a, b)) = s.split_once('-') {
        let (a, b): (u64, u64) = (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
        );
        if a > b {
            return Err(bad());
        }
        (a..=b).collect()
    } else {
        s.split(',')
            .map(|t| t.trim().parse().map_err(|_| bad()))
            .collect::<std::result::Result<_, _>>()?
    };
    let mut sorted = seeds.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if seeds.is_empty() || sorted.len() != seeds.len() {
        return Err(bad());
    }
    Ok(seeds)
}

/// Write the plan of `config` over `seeds` into `out`.
pub fn plan_to(
    config: &Path,
    seeds: &[u64],
    steps: u64,
    data: Option<PathBuf>,
    out: &Path,
) -> Result<(SeedsPlan, Vec<SeedJob>)> {
    ensure!(steps > 0, "--steps must be positive");
    let (cfg, text) = Td3Config::load_standalone(config)?;
    let plan = SeedsPlan {
        config_path: config.display().to_string(),
        config_text: text,
        departures: departures(&cfg),
        config: cfg,
        steps,
        seeds: seeds.to_vec(),
        data,
        fd_followers: 30,
        fd_duration_s: 900.0,
    };
    let jobs: Vec<SeedJob> = seeds
        .iter()
        .enumerate()
        .map(|(index, &seed)| SeedJob {
            index,
            seed,
            run_dir: format!("seed-{seed}"),
        })
        .collect();
    let o = OutDir::create(out)?;
    o.write_json("plan.json", &plan)?;
    let mut lines = String::new();
    for j in &jobs {
        lines.push_str(&serde_json::to_string(j)?);
        lines.push('\n');
    }
    o.write_bytes("plan.jsonl", lines.as_bytes())?;
    Ok((plan, jobs))
}

/// Read a plan written by [`plan_to`]; errors name the file and line.
pub fn read_plan(dir: &Path) -> Result<(SeedsPlan, Vec<SeedJob>)> {
    let p = dir.join("plan.json");
    let text =
        std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
    let plan: SeedsPlan = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a seeds plan", p.display()))?;
    let p = dir.join("plan.jsonl");
    let text =
        std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
    let jobs = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l)
                .with_context(|| format!("{}:{}: not a seed job", p.display(), i + 1))
        })
        .collect::<Result<Vec<SeedJob>>>()?;
    Ok((plan, jobs))
}

/// One seed's line of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedRow {
    /// The training seed.
    pub seed: u64,
    /// The validation pick: `actor_best.json`, or `None` when no
    /// validation was collision-free (the seed then fails).
    pub pick: Option<String>,
    /// The validation's episode of the pick.
    pub pick_episode: Option<u64>,
    /// The command lag selected for the pick (its stages; empty: none).
    #[serde(default)]
    pub command_lag: serde_json::Value,
    /// Test-event collisions at T = 1.0, 1.5, 2.0 s.
    pub collisions: Vec<usize>,
    /// Mean |jerk| on the test events at each T, m/s³.
    pub jerk_mps3: Vec<f64>,
    /// IDM's mean |jerk| on the same events at each T, m/s³.
    pub idm_jerk_mps3: Vec<f64>,
    /// Mean time gap on the test events at each T, s (`None`: no step
    /// with a time gap).
    pub mean_time_gap_s: Vec<Option<f64>>,
    /// Worst |settled gap − S*| over §9.7's steady rows, m.
    pub steady_worst_error_m: Option<f64>,
    /// Approaches that reach S* (of all approach rows).
    pub approaches_reached: (usize, usize),
    /// Largest L2 ratio or frequency gain and largest peak ratio of the
    /// braking platoons at the checked T.
    pub string_max_ratio: Option<f64>,
    /// Largest peak ratio.
    pub string_max_peak_ratio: Option<f64>,
    /// RL 100 % capacity of the quick FD at T = 1.5 s, veh/h (`None`: no
    /// parallelogram, the platoon came apart).
    pub capacity_veh_h: Option<f64>,
    /// Each line of §9.7 (and the test-event lines), with whether it holds.
    pub lines: Vec<(String, bool)>,
    /// Every line holds.
    pub meets_all: bool,
}

impl SeedRow {
    /// The row of a seed with no collision-free validation: no pick, every
    /// line failed.
    ///
    /// ```
    /// let r = headway_report::commands::seeds::SeedRow::without_pick(5, vec![0.4]);
    /// assert!(r.pick.is_none() && !r.meets_all && r.lines.len() == 1);
    /// ```
    pub fn without_pick(seed: u64, idm_jerk_mps3: Vec<f64>) -> Self {
        Self {
            seed,
            pick: None,
            pick_episode: None,
            command_lag: serde_json::json!([]),
            collisions: vec![],
            jerk_mps3: vec![],
            idm_jerk_mps3,
            mean_time_gap_s: vec![],
            steady_worst_error_m: None,
            approaches_reached: (0, 0),
            string_max_ratio: None,
            string_max_peak_ratio: None,
            capacity_veh_h: None,
            lines: vec![("a collision-free validation".into(), false)],
            meets_all: false,
        }
    }
}

/// Train (or read the finished run of) `job` and assess its pick beside
/// `idm_jerk_mps3` ([`idm_jerk`]).
pub fn run_job(
    plan: &SeedsPlan,
    job: &SeedJob,
    dir: &Path,
    idm_jerk_mps3: &[f64],
) -> Result<SeedRow> {
    let run = dir.join(&job.run_dir);
    if !run.join("training.json").exists() {
        let cfg_file = dir.join("recipe.toml");
        if !cfg_file.exists() {
            OutDir::create(dir)?.write_bytes("recipe.toml", plan.config_text.as_bytes())?;
        }
        let resume = run.join("checkpoint.json").exists();
        train(&TrainOptions {
            config: cfg_file,
            out: run.clone(),
            data: plan.data.clone(),
            train: None,
            validation: None,
            split_seed: 1,
            episodes: None,
            steps: Some(plan.steps),
            seed: Some(job.seed),
            resume,
        })
        .with_context(|| format!("training seed {}", job.seed))?;
    }
    let row = assess(plan, job.seed, &run, idm_jerk_mps3)?;
    OutDir::create(&run)?.write_json("assessment.json", &row)?;
    Ok(row)
}

/// The jobs of `shard`, in plan order (IDM's baseline once, in [`idm_dir`]).
pub fn run_shard(dir: &Path, shard: Shard) -> Result<Vec<SeedRow>> {
    let (plan, jobs) = read_plan(dir)?;
    let idm = idm_jerk(&plan, &idm_dir(dir, shard))?;
    jobs.iter()
        .filter(|j| shard.owns(j.index))
        .map(|j| run_job(&plan, j, dir, &idm))
        .collect()
}

/// Where `shard` of the sweep in `dir` writes IDM's baseline: a folder per
/// shard, since shards start together on a scheduler and two writers of one
/// `eval.json` collide when they move it into place.
///
/// ```
/// use std::path::Path;
/// use headway_report::commands::reproduce::Shard;
/// use headway_report::commands::seeds::idm_dir;
/// let d = Path::new("runs/s");
/// assert_ne!(idm_dir(d, Shard { index: 0, count: 2 }), idm_dir(d, Shard { index: 1, count: 2 }));
/// assert_eq!(idm_dir(d, Shard::ALL), Path::new("runs/s/idm/shard-0-of-1"));
/// ```
pub fn idm_dir(dir: &Path, shard: Shard) -> PathBuf {
    dir.join("idm")
        .join(format!("shard-{}-of-{}", shard.index, shard.count))
}

/// The test events of `plan`'s data.
fn test_events(plan: &SeedsPlan) -> Result<PathBuf> {
    Ok(headway_io::data_dir::test_events(
        &headway_io::data_dir::resolve(plan.data.as_deref())?,
    ))
}

/// IDM's mean |jerk| on the test events at each of [`TIME_GAPS_S`], m/s³
/// (its `eval.json` files in `out/T`).
pub fn idm_jerk(plan: &SeedsPlan, out: &Path) -> Result<Vec<f64>> {
    let events = test_events(plan)?;
    let idm = PolicyFile::Idm(IdmSet::Spec);
    TIME_GAPS_S
        .iter()
        .map(|&t| {
            Ok(eval_to(&idm, "idm", &events, t, &out.join(t.to_string()))?
                .summary
                .mean_abs_jerk)
        })
        .collect()
}

/// The largest of `values` (`None`: none).
fn max_opt(values: impl Iterator<Item = f64>) -> Option<f64> {
    values.reduce(f64::max)
}

/// The episode `actor_best.json` was taken at (`None`: not recorded).
fn pick_episode(path: &Path) -> Option<u64> {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    v.get("episodes").and_then(|e| e.as_u64())
}

/// Assess the pick of the run in `run`: characterise it, follow the test
/// events at each T (beside IDM's `idm_jerk_mps3`), and a quick FD of an
/// all-RL platoon.
pub fn assess(plan: &SeedsPlan, seed: u64, run: &Path, idm_jerk_mps3: &[f64]) -> Result<SeedRow> {
    let pick = run.join("actor_best.json");
    let events = test_events(plan)?;
    let idm_jerk = idm_jerk_mps3.to_vec();
    if !pick.exists() {
        return Ok(SeedRow::without_pick(seed, idm_jerk));
    }
    let bare = load(
        pick.to_str().context("a run folder that is not UTF-8")?,
        IdmSet::Spec,
    )?;
    let (selection, _, _) = select_over_validated(&bare, &default_alphas(), &Default::default())
        .with_context(|| format!("selecting the command lag of {}", pick.display()))?;
    let lag_file = run.join("assess").join(command_lag::FILE_NAME);
    OutDir::create(&run.join("assess"))?.write_bytes(
        command_lag::FILE_NAME,
        command_lag::to_toml(
            &selection.lag,
            "Selected by `headway seeds run` (headway command-lag)",
        )
        .as_bytes(),
    )?;
    let policy = bare.with_command_lag(selection.lag.clone(), lag_file)?;
    let name = pick.display().to_string();
    let opts = CharacterizeOptions::new(false);
    let ch = characterize_to(&policy, &name, &opts, &run.join("assess/characterize"))?;
    let res = &ch.result;
    let (mut collisions, mut jerk, mut time_gap) = (Vec::new(), Vec::new(), Vec::new());
    for t in TIME_GAPS_S {
        let r = eval_to(
            &policy,
            &name,
            &events,
            t,
            &run.join(format!("assess/eval-{t}")),
        )?;
        collisions.push(r.summary.collisions);
        jerk.push(r.summary.mean_abs_jerk);
        time_gap.push(r.summary.mean_time_gap_s);
    }
    let req = &opts.config.requirements;
    let steady_worst = max_opt(
        res.steady
            .iter()
            .filter(|s| req.checks_time_gap(s.time_gap_s) && req.checks_speed(s.speed_mps))
            .map(|s| (s.settled_gap_m - s.s_star_m).abs()),
    );
    let checked_string = || {
        res.string
            .iter()
            .filter(|s| req.checks_time_gap(s.time_gap_s))
    };
    let capacity = quick_capacity(plan, &policy)?;
    let mut lines: Vec<(String, bool)> = res
        .checks
        .all()
        .iter()
        .map(|c| (c.what.clone(), c.holds))
        .collect();
    lines.push((
        "0 collisions on the test events at each T".into(),
        collisions.iter().all(|&c| c == 0),
    ));
    lines.push((
        "mean time gap grows with T".into(),
        time_gap
            .windows(2)
            .all(|w| matches!((w[0], w[1]), (Some(a), Some(b)) if b > a)),
    ));
    for ((t, j), i) in TIME_GAPS_S.iter().zip(&jerk).zip(&idm_jerk) {
        lines.push((format!("mean |jerk| below IDM's at T = {t} s"), j < i));
    }
    let meets_all = lines.iter().all(|(_, ok)| *ok);
    Ok(SeedRow {
        seed,
        pick: Some("actor_best.json".into()),
        pick_episode: pick_episode(&pick),
        command_lag: command_lag::describe(&selection.lag),
        collisions,
        jerk_mps3: jerk,
        idm_jerk_mps3: idm_jerk,
        mean_time_gap_s: time_gap,
        steady_worst_error_m: steady_worst,
        approaches_reached: (
            res.approach.iter().filter(|a| a.reach_s.is_some()).count(),
            res.approach.len(),
        ),
        string_max_ratio: max_opt(
            checked_string().map(|s| s.max_l2_ratio.max(s.max_gain.unwrap_or(0.0))),
        ),
        string_max_peak_ratio: max_opt(checked_string().map(|s| s.max_peak_ratio)),
        capacity_veh_h: capacity,
        lines,
        meets_all,
    })
}

/// Capacity of an all-RL platoon at T = 1.5 s behind the OU leader of
/// seed 1 (`plan.fd_followers` followers, `plan.fd_duration_s` s), veh/h.
fn quick_capacity(plan: &SeedsPlan, policy: &PolicyFile) -> Result<Option<f64>> {
    let ou_cfg = OuConfig {
        total_s: plan.fd_duration_s,
        ..OuConfig::default()
    };
    let leader = ou::generate(&ou_cfg, 1).context("the quick FD's OU leader")?;
    let platoon = PlatoonConfig::uniform(plan.fd_followers, 1.5, 1);
    let mut model = policy.model()?;
    let sim = simulate(&platoon, &leader.leader, &mut [model.as_mut()])
        .context("the quick FD's platoon")?;
    Ok(estimate(&sim.trajectories, &FdConfig::default(), 1)
        .ok()
        .map(|f| f.capacity_veh_h))
}

/// What `DIR/seeds.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SeedsTable {
    /// Provenance.
    pub run: RunInfo,
    /// The plan.
    pub plan: SeedsPlan,
    /// One row per seed, in plan order.
    pub rows: Vec<SeedRow>,
    /// Seeds whose pick meets every line.
    pub seeds_meeting_all: usize,
    /// The baseline sweep (`--baseline`), for the ablation.
    pub baseline: Option<Box<SeedsTable>>,
}

/// Read every job's `assessment.json` (a missing one is an error that
/// names it) and write `seeds.md` and `seeds.json` into `dir`.
pub fn merge(dir: &Path, baseline: Option<&Path>) -> Result<SeedsTable> {
    let (plan, jobs) = read_plan(dir)?;
    let mut rows = Vec::new();
    for j in &jobs {
        let p = dir.join(&j.run_dir).join("assessment.json");
        let text = std::fs::read_to_string(&p).with_context(|| {
            format!(
                "cannot read {} (run `headway seeds run` on its shard first)",
                p.display()
            )
        })?;
        rows.push(
            serde_json::from_str(&text)
                .with_context(|| format!("{}: not an assessment", p.display()))?,
        );
    }
    let baseline = match baseline {
        Some(b) => {
            if b == dir {
                bail!("--baseline {} is the sweep itself", b.display());
            }
            Some(Box::new(merge(b, None)?))
        }
        None => None,
    };
    let seeds_meeting_all = rows.iter().filter(|r: &&SeedRow| r.meets_all).count();
    let table = SeedsTable {
        run: RunInfo::new(
            "seeds merge",
            None,
            serde_json::json!({ "dir": dir.display().to_string() }),
        ),
        plan,
        rows,
        seeds_meeting_all,
        baseline,
    };
    let o = OutDir::create(dir)?;
    o.write_json("seeds.json", &table)?;
    o.write_bytes("seeds.md", markdown(&table).as_bytes())?;
    Ok(table)
}

fn fmt_list(x: &[f64], digits: usize) -> String {
    if x.is_empty() {
        return "-".into();
    }
    x.iter()
        .map(|v| format!("{v:.digits$}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

fn fmt_opt(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The table as Markdown: one row per seed, then the lines that fail.
///
/// ```
/// // An empty sweep still names its recipe.
/// use headway_report::commands::seeds::{markdown, SeedsPlan, SeedsTable};
/// let plan = SeedsPlan { config_path: "r.toml".into(), config_text: String::new(), config: Default::default(), departures: vec![],
///     steps: 10, seeds: vec![], data: None, fd_followers: 30, fd_duration_s: 900.0 };
/// let t = SeedsTable { run: headway_io::output::RunInfo::new("seeds merge", None, serde_json::json!({})),
///     plan, rows: vec![], seeds_meeting_all: 0, baseline: None };
/// assert!(markdown(&t).contains("r.toml") && markdown(&t).contains("0 of 0 seeds"));
/// ```
pub fn markdown(t: &SeedsTable) -> String {
    let mut s = String::new();
    section(&mut s, t);
    if let Some(b) = &t.baseline {
        s.push_str("\n## Baseline (ablation)\n\n");
        section(&mut s, b);
    }
    s
}

fn section(s: &mut String, t: &SeedsTable) {
    use std::fmt::Write;
    let p = &t.plan;
    let _ = writeln!(
        s,
        "Recipe `{}`, {} steps per seed: {} of {} seeds meet every line of docs/science.md §9.7 and the test-event lines.\n",
        p.config_path,
        p.steps,
        t.seeds_meeting_all,
        t.rows.len()
    );
    s.push_str("| seed | pick (episode) | command lag α (up to T s) | test collisions T 1.0/1.5/2.0 | mean abs jerk (IDM) m/s³ | mean time gap s | worst steady error m | approaches | string max L2 / peak ratio | RL 100 % capacity veh/h | all lines |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in &t.rows {
        let lag: Vec<String> = r
            .command_lag
            .as_array()
            .map(|stages| {
                stages
                    .iter()
                    .map(|st| format!("{} ({})", st["alpha"], st["up_to_time_gap_s"]))
                    .collect()
            })
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} ({}) | {} | {} | {}/{} | {} / {} | {} | {} |",
            r.seed,
            r.pick.as_ref().map_or("none".to_string(), |p| format!(
                "{p} ({})",
                r.pick_episode.map_or("-".into(), |e| e.to_string())
            )),
            if lag.is_empty() {
                "none".into()
            } else {
                lag.join(", ")
            },
            if r.collisions.is_empty() {
                "-".into()
            } else {
                r.collisions
                    .iter()
                    .map(|c| c.to_string())
                    .collect::<Vec<_>>()
                    .join(" / ")
            },
            fmt_list(&r.jerk_mps3, 3),
            fmt_list(&r.idm_jerk_mps3, 3),
            r.mean_time_gap_s
                .iter()
                .map(|t| fmt_opt(*t, 2))
                .collect::<Vec<_>>()
                .join(" / "),
            fmt_opt(r.steady_worst_error_m, 2),
            r.approaches_reached.0,
            r.approaches_reached.1,
            fmt_opt(r.string_max_ratio, 4),
            fmt_opt(r.string_max_peak_ratio, 4),
            fmt_opt(r.capacity_veh_h, 0),
            if r.meets_all { "yes" } else { "no" },
        );
    }
    s.push_str("\nLines that fail, per seed:\n\n");
    for r in &t.rows {
        let failing: Vec<&str> = r
            .lines
            .iter()
            .filter(|(_, ok)| !ok)
            .map(|(w, _)| w.as_str())
            .collect();
        let _ = writeln!(
            s,
            "- seed {}: {}",
            r.seed,
            if failing.is_empty() {
                "none".to_string()
            } else {
                failing.join("; ")
            }
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recipe(dir: &Path) -> PathBuf {
        let p = dir.join("r.toml");
        std::fs::write(&p, "episodes = 3\n[reference]\nweight = 2.0\n").unwrap();
        p
    }

    #[test]
    fn a_plan_reads_back_and_a_merge_names_the_missing_assessment() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("sweep");
        let (plan, jobs) = plan_to(&recipe(dir.path()), &[3, 1], 1000, None, &out).unwrap();
        assert_eq!(plan.config.reference.weight, 2.0);
        assert!(plan.departures.iter().any(|d| d.key == "reference.weight"));
        let (back, back_jobs) = read_plan(&out).unwrap();
        assert_eq!((back, back_jobs.clone()), (plan, jobs));
        assert_eq!(back_jobs[1].run_dir, "seed-1");
        let e = format!("{:#}", merge(&out, None).unwrap_err());
        assert!(e.contains("seed-3") && e.contains("assessment.json"), "{e}");
    }

    #[test]
    fn a_bad_plan_line_is_named_by_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("sweep");
        plan_to(&recipe(dir.path()), &[1], 1000, None, &out).unwrap();
        std::fs::write(
            out.join("plan.jsonl"),
            "{\"index\":0,\"seed\":1,\"run_dir\":\"seed-1\"}\nnot json\n",
        )
        .unwrap();
        let e = format!("{:#}", read_plan(&out).unwrap_err());
        assert!(e.contains("plan.jsonl:2"), "{e}");
    }

    #[test]
    fn a_seed_without_a_validated_actor_fails_every_line() {
        let r = SeedRow::without_pick(1, vec![0.4]);
        let plan = read_plan_fixture();
        let t = SeedsTable {
            run: RunInfo::new("seeds merge", None, serde_json::json!({})),
            plan,
            rows: vec![r],
            seeds_meeting_all: 0,
            baseline: None,
        };
        let md = markdown(&t);
        assert!(
            md.contains("| 1 | none |") && md.contains("- seed 1: a collision-free validation"),
            "{md}"
        );
    }

    fn read_plan_fixture() -> SeedsPlan {
        SeedsPlan {
            config_path: "r.toml".into(),
            config_text: String::new(),
            config: Td3Config::default(),
            departures: vec![],
            steps: 1,
            seeds: vec![1],
            data: None,
            fd_followers: 30,
            fd_duration_s: 900.0,
        }
    }
}
