//! The plan of `reproduce`: every (scenario, seed) platoon run and every
//! fuel run as an independent [`Job`], written as JSON lines so that a
//! cluster scheduler can run them in shards (`headway sweep`).
//!
//! `DIR/plan.json` holds the [`PlanHeader`] (protocol, configs, policy and
//! data found, what is skipped and why); `DIR/plan.jsonl` one [`Job`] a
//! line. A job carries everything it needs: running it alone gives the
//! same bytes as running it among all others.

use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};

use super::super::models::IdmSet;
use super::super::policy_file;
use headway_io::output::OutDir;
use headway_rl::departures::{departures, Departure};
use headway_sim::fd::FdConfig;
use headway_sim::fuel::trip::BootstrapConfig;
use headway_sim::fuel::{BinConfig, Units, VtCpfmParams};
use headway_sim::leaders::ou::OuConfig;
use headway_sim::models::idm::IdmParams;
use headway_sim::models::PolicyInfo;

/// Default folder of the shipped policy (`actor.json`, `policy.hwp`).
pub const DEFAULT_POLICY_DIR: &str = "policies/td3-i80";

/// The files `merge` writes from a plan's results, removed by
/// [`Plan::write`] when a new plan replaces the old one.
///
/// ```
/// assert!(headway_report::commands::reproduce::plan::REPORT_FILES.contains(&"report.md"));
/// ```
pub const REPORT_FILES: [&str; 3] = ["report.md", "report.json", "timing.json"];

/// The policy folder of `flag`, or [`DEFAULT_POLICY_DIR`] in the workspace
/// (as the data folder is found relative to it, so a run from another
/// folder finds the shipped policy); an error naming `--policy-dir` when
/// the folder does not exist.
///
/// ```
/// use headway_report::commands::reproduce::plan::policy_dir;
/// assert!(policy_dir(None).unwrap().join("policy.hwp").is_file());
/// let e = policy_dir(Some("/no/such/dir".as_ref())).unwrap_err().to_string();
/// assert!(e.contains("--policy-dir /no/such/dir"), "{e}");
/// ```
pub fn policy_dir(flag: Option<&Path>) -> Result<PathBuf> {
    let dir = match flag {
        Some(d) => d.to_path_buf(),
        None => headway_io::data_dir::workspace_root().join(DEFAULT_POLICY_DIR),
    };
    if !dir.is_dir() {
        anyhow::bail!(
            "--policy-dir {}: no such folder (it holds actor.json and policy.hwp; the shipped policy is {DEFAULT_POLICY_DIR} in the repository)",
            dir.display()
        );
    }
    Ok(dir)
}

/// What defines a plan (the flags of `reproduce` and `sweep plan`).
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    /// Seeds per scenario (seeds 1..=N).
    pub seeds: u64,
    /// The quick protocol for tests ([`Protocol::new`]).
    pub quick: bool,
    /// Followers per platoon instead of the protocol's.
    pub followers: Option<u64>,
    /// Plan only the jobs whose id contains one of these words (empty: all).
    pub only: Vec<String>,
    /// Folder of the policy: `actor.json` (float TD3) and `policy.hwp` (firmware).
    pub policy_dir: PathBuf,
    /// The data folder (`None`: `$HEADWAY_DATA` or the default).
    pub data: Option<PathBuf>,
}

/// The size of the protocol (docs/science.md §5: 100 followers, a 900 s leader; §7:
/// the 403 test events at T = 1.5 s).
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
    /// The T mixtures: `(T s, percent)` shares, in the paper's order.
    pub mixtures: Vec<Vec<(f64, f64)>>,
    /// RL penetrations, percent (docs/science.md §5), at `penetration_time_gap_s`.
    pub penetrations: Vec<f64>,
    /// Time gap of the penetration scenarios and the fuel comparison, s.
    pub penetration_time_gap_s: f64,
    /// Test events followed in the fuel comparison (`None`: all).
    pub fuel_events: Option<usize>,
}

impl Protocol {
    /// The protocol named by the flags.
    ///
    /// ```
    /// let p = headway_report::commands::reproduce::Protocol::new(5, false);
    /// assert_eq!((p.seeds.len(), p.followers, p.duration_s), (5, 100, 900.0));
    /// assert_eq!(p.mixtures.len(), 4);
    /// assert_eq!(headway_report::commands::reproduce::Protocol::new(5, true).seeds, vec![1, 2]);
    /// ```
    pub fn new(seeds: u64, quick: bool) -> Self {
        let (seeds, followers, fuel_events) = if quick {
            (2, 30, Some(120))
        } else {
            (seeds, 100, None)
        };
        Self {
            seeds: (1..=seeds).collect(),
            followers,
            duration_s: 900.0,
            time_gaps_s: vec![1.0, 1.5, 2.0],
            mixtures: vec![
                vec![(1.0, 60.0), (1.5, 20.0), (2.0, 20.0)],
                vec![(1.0, 20.0), (1.5, 60.0), (2.0, 20.0)],
                vec![(1.0, 34.0), (1.5, 33.0), (2.0, 33.0)],
                vec![(1.0, 20.0), (1.5, 20.0), (2.0, 60.0)],
            ],
            penetrations: vec![0.0, 25.0, 50.0, 75.0, 100.0],
            penetration_time_gap_s: 1.5,
            fuel_events,
        }
    }
}

/// Who drives a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Driver {
    /// IDM, the paper's parameter set.
    Idm,
    /// The float TD3 policy (`actor.json`).
    Td3,
    /// The firmware controller running `policy.hwp`.
    Firmware,
}

impl Driver {
    /// Label in names and legends.
    pub fn label(self) -> &'static str {
        match self {
            Driver::Idm => "IDM",
            Driver::Td3 => "RL",
            Driver::Firmware => "RL firmware",
        }
    }
}

/// How the platoon's positions are filled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// Every follower `driver` with time gap `time_gap_s`.
    Single {
        /// The model.
        driver: Driver,
        /// T, s.
        time_gap_s: f64,
    },
    /// Every follower `driver`, time gaps mixed (`(T s, percent)`).
    Mix {
        /// The model.
        driver: Driver,
        /// The shares.
        shares: Vec<(f64, f64)>,
    },
    /// `percent` % TD3, the rest IDM, all at `time_gap_s`.
    Penetration {
        /// RL share, %.
        percent: f64,
        /// T, s.
        time_gap_s: f64,
    },
}

/// One platoon scenario of docs/science.md §5.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// Stable key (file names, lookups): `td3-T1.5`, `pen-25`, ...
    pub key: String,
    /// Human name.
    pub name: String,
    /// The positions.
    pub layout: Layout,
}

impl Scenario {
    /// The drivers it needs.
    pub fn drivers(&self) -> Vec<Driver> {
        match &self.layout {
            Layout::Single { driver, .. } | Layout::Mix { driver, .. } => vec![*driver],
            Layout::Penetration { percent, .. } => {
                let mut d = Vec::new();
                if *percent > 0.0 {
                    d.push(Driver::Td3);
                }
                if *percent < 100.0 {
                    d.push(Driver::Idm);
                }
                d
            }
        }
    }
}

/// Key of a single-T scenario.
pub fn single_key(driver: Driver, t: f64) -> String {
    let d = match driver {
        Driver::Idm => "idm",
        Driver::Td3 => "td3",
        Driver::Firmware => "firmware",
    };
    format!("{d}-T{t:.1}")
}

/// Key of a mixture scenario (`td3-mix-60-20-20`).
pub fn mix_key(shares: &[(f64, f64)]) -> String {
    let p: Vec<String> = shares.iter().map(|(_, p)| format!("{p:.0}")).collect();
    format!("td3-mix-{}", p.join("-"))
}

/// Key of a penetration scenario: 0 % is `idm-T…`, 100 % is `td3-T…`
/// (the same runs as the single-T scenarios), others `pen-25` etc.
pub fn penetration_key(percent: f64, t: f64) -> String {
    if percent <= 0.0 {
        single_key(Driver::Idm, t)
    } else if percent >= 100.0 {
        single_key(Driver::Td3, t)
    } else {
        format!("pen-{percent:.0}")
    }
}

/// Every scenario of the protocol (each once; the 0 % and 100 %
/// penetrations are the IDM and RL single-T runs at the same T).
pub fn scenarios(p: &Protocol) -> Vec<Scenario> {
    let mut s = Vec::new();
    for driver in [Driver::Td3, Driver::Idm] {
        for &t in &p.time_gaps_s {
            s.push(Scenario {
                key: single_key(driver, t),
                name: format!("{} T = {t:.1} s", driver.label()),
                layout: Layout::Single {
                    driver,
                    time_gap_s: t,
                },
            });
        }
    }
    for m in &p.mixtures {
        let parts: Vec<String> = m
            .iter()
            .map(|(t, p)| format!("{t:.1} s {p:.0} %"))
            .collect();
        s.push(Scenario {
            key: mix_key(m),
            name: format!("RL T mix {}", parts.join(" / ")),
            layout: Layout::Mix {
                driver: Driver::Td3,
                shares: m.clone(),
            },
        });
    }
    let t = p.penetration_time_gap_s;
    for &pct in &p.penetrations {
        if pct > 0.0 && pct < 100.0 {
            s.push(Scenario {
                key: penetration_key(pct, t),
                name: format!("RL {pct:.0} % (T = {t:.1} s), IDM the rest"),
                layout: Layout::Penetration {
                    percent: pct,
                    time_gap_s: t,
                },
            });
        }
    }
    s.push(Scenario {
        key: single_key(Driver::Firmware, t),
        name: format!("RL firmware 100 % (T = {t:.1} s)"),
        layout: Layout::Single {
            driver: Driver::Firmware,
            time_gap_s: t,
        },
    });
    s
}

/// One fuel run (docs/science.md §7): a model over the test events.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FuelVariant {
    /// Stable key: `idm-si`, `td3-si`, `firmware-si`, `idm-seed-literal`, ...
    pub key: String,
    /// The model.
    pub driver: Driver,
    /// IDM parameters when `driver` is IDM.
    pub idm_set: IdmSet,
    /// VT-CPFM-1 units.
    pub units: Units,
    /// T, s.
    pub time_gap_s: f64,
}

/// The fuel runs: the comparison, the firmware's, and the sensitivity block.
pub fn fuel_variants(t: f64) -> Vec<FuelVariant> {
    let v = |key: &str, driver, idm_set, units| FuelVariant {
        key: key.into(),
        driver,
        idm_set,
        units,
        time_gap_s: t,
    };
    vec![
        v("idm-si", Driver::Idm, IdmSet::Spec, Units::Si),
        v("td3-si", Driver::Td3, IdmSet::Spec, Units::Si),
        v("firmware-si", Driver::Firmware, IdmSet::Spec, Units::Si),
        v(
            "idm-seed-literal",
            Driver::Idm,
            IdmSet::Spec,
            Units::SeedLiteral,
        ),
        v(
            "td3-seed-literal",
            Driver::Td3,
            IdmSet::Spec,
            Units::SeedLiteral,
        ),
        v(
            "idm-treiber2000-si",
            Driver::Idm,
            IdmSet::Treiber2000,
            Units::Si,
        ),
    ]
}

/// What a job does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JobKind {
    /// A platoon behind the OU leader of `seed`, and its FD (docs/science.md §5-6).
    Fd {
        /// The scenario.
        scenario: Scenario,
        /// Seed of the leader, the gaps, the assignment and the FD shuffle.
        seed: u64,
        /// Also draw the time-space and flow-density figures of this run.
        figures: bool,
    },
    /// A model over the test events, binned by speed (docs/science.md §7).
    Fuel {
        /// The variant.
        variant: FuelVariant,
    },
}

/// One line of `plan.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    /// Position in the plan (shard `I/N` runs the jobs with `index % N == I`).
    pub index: usize,
    /// Unique id, used as the result's file name.
    pub id: String,
    /// The work.
    pub kind: JobKind,
}

impl Job {
    /// Rough relative cost, to start the long jobs first.
    pub fn cost(&self, p: &Protocol) -> f64 {
        let w = |d: Driver| match d {
            Driver::Idm => 1.0,
            Driver::Td3 => 1.5,
            Driver::Firmware => 6.0,
        };
        match &self.kind {
            JobKind::Fd { scenario, .. } => {
                2.0 + scenario.drivers().into_iter().map(w).fold(0.0, f64::max) * p.followers as f64
                    / 100.0
            }
            JobKind::Fuel { variant } => 0.5 * w(variant.driver),
        }
    }
}

/// `plan.json`: everything the jobs share.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanHeader {
    /// The protocol.
    pub protocol: Protocol,
    /// The FD method (docs/science.md §6).
    pub fd: FdConfig,
    /// The OU leader (docs/science.md §4), `total_s` = the protocol's duration.
    pub ou: OuConfig,
    /// IDM (docs/science.md §5).
    pub idm: IdmParams,
    /// VT-CPFM-1 (docs/science.md §3), SI units; the seed-literal runs change `units` only.
    pub fuel: VtCpfmParams,
    /// Speed bins and their minimum occupancy (docs/science.md §7).
    pub bins: BinConfig,
    /// The paired bootstrap of the trip-level fuel gains over the test
    /// events (docs/science.md §7): resamples and seed.
    #[serde(default)]
    pub bootstrap: BootstrapConfig,
    /// `--policy-dir` as given.
    pub policy_dir: String,
    /// The float policy, if `actor.json` was found.
    pub td3: Option<PolicyInfo>,
    /// The firmware policy, if `policy.hwp` was found.
    pub firmware: Option<PolicyInfo>,
    /// The training curve of the policy, if found.
    pub training_curve: Option<String>,
    /// How the policy's training config departs from the paper's printed
    /// reward and the TD3 reference (from `actor.json`'s `run.config`).
    #[serde(default)]
    pub training_departures: Vec<Departure>,
    /// The test events file, if the data was found.
    pub events_file: Option<String>,
    /// Parts of the protocol not planned, with the reason.
    pub skipped: Vec<String>,
    /// Number of jobs in `plan.jsonl`.
    pub jobs: usize,
}

/// A plan: its header and its jobs.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Shared settings.
    pub header: PlanHeader,
    /// The jobs, in order.
    pub jobs: Vec<Job>,
}

const HOW_TO_GET_DATA: &str =
    "set HEADWAY_DATA or --data to a folder holding ngsim-i80/ (see data/README.md)";

impl Plan {
    /// The plan for `args`: looks for the policy files and the data, plans
    /// what can run and records what cannot.
    pub fn new(args: &PlanRequest) -> Result<Self> {
        let mut protocol = Protocol::new(args.seeds, args.quick);
        if let Some(n) = args.followers {
            protocol.followers = n as usize;
        }
        let mut skipped = Vec::new();
        let actor = args.policy_dir.join("actor.json");
        let blob = args.policy_dir.join("policy.hwp");
        let dir = args.policy_dir.display();
        let mut training_departures = Vec::new();
        let td3 = if actor.is_file() {
            if let Some(cfg) = policy_file::training_config(&actor)? {
                training_departures = departures(&cfg);
            }
            Some(policy_file::load_actor(&actor)?.info())
        } else {
            skipped.push(format!(
                "every RL scenario, the RL fuel comparison and the RL rows of the sensitivity block: no {} (train a policy with `headway train` and put its actor.json there, or pass --policy-dir)",
                actor.display()
            ));
            None
        };
        let firmware = if blob.is_file() {
            Some(policy_file::load_blob(&blob)?.info())
        } else {
            skipped.push(format!(
                "the firmware-controller scenario and fuel run: no {} (export one with `headway export`, or pass --policy-dir)",
                blob.display()
            ));
            None
        };
        let curve = args.policy_dir.join("curve.csv");
        let training_curve = if curve.is_file() {
            Some(curve.display().to_string())
        } else {
            skipped.push(format!("the training-curve figure: no curve.csv in {dir}"));
            None
        };
        let events_file = match headway_io::data_dir::resolve(args.data.as_deref()) {
            Ok(d) => Some(headway_io::data_dir::test_events(&d).display().to_string()),
            Err(e) => {
                skipped.push(format!(
                    "the fuel comparison and the sensitivity block on the NGSIM test events ({HOW_TO_GET_DATA}): {}",
                    format!("{e:#}").lines().next().unwrap_or("")
                ));
                None
            }
        };
        let available = |d: Driver| match d {
            Driver::Idm => true,
            Driver::Td3 => td3.is_some(),
            Driver::Firmware => firmware.is_some(),
        };
        let figure_key = if td3.is_some() {
            single_key(Driver::Td3, protocol.penetration_time_gap_s)
        } else {
            single_key(Driver::Idm, protocol.penetration_time_gap_s)
        };
        let mut jobs = Vec::new();
        for s in scenarios(&protocol) {
            if !s.drivers().into_iter().all(available) {
                continue;
            }
            for &seed in &protocol.seeds {
                let figures = s.key == figure_key && seed == protocol.seeds[0];
                jobs.push(Job {
                    index: jobs.len(),
                    id: format!("fd-{}-seed{seed}", s.key),
                    kind: JobKind::Fd {
                        scenario: s.clone(),
                        seed,
                        figures,
                    },
                });
            }
        }
        if events_file.is_some() {
            for v in fuel_variants(protocol.penetration_time_gap_s) {
                if available(v.driver) {
                    jobs.push(Job {
                        index: jobs.len(),
                        id: format!("fuel-{}", v.key),
                        kind: JobKind::Fuel { variant: v },
                    });
                }
            }
        }
        let ou = OuConfig {
            total_s: protocol.duration_s,
            ..OuConfig::default()
        };
        let header = PlanHeader {
            fd: FdConfig::default(),
            ou,
            idm: IdmParams::spec(),
            fuel: VtCpfmParams::default(),
            bins: BinConfig::default(),
            bootstrap: BootstrapConfig::default(),
            policy_dir: args.policy_dir.display().to_string(),
            td3,
            firmware,
            training_curve,
            training_departures,
            events_file,
            skipped,
            jobs: jobs.len(),
            protocol,
        };
        Ok(Self { header, jobs }.only(&args.only))
    }

    /// Keep the jobs whose id contains one of `words` (all when empty),
    /// renumbered, and record the filter under `skipped`.
    pub fn only(mut self, words: &[String]) -> Self {
        if words.is_empty() {
            return self;
        }
        let before = self.jobs.len();
        self.jobs
            .retain(|j| words.iter().any(|w| j.id.contains(w.as_str())));
        for (i, j) in self.jobs.iter_mut().enumerate() {
            j.index = i;
        }
        self.header.jobs = self.jobs.len();
        self.header.skipped.push(format!(
            "{} of {before} jobs: not matching --only {}",
            before - self.jobs.len(),
            words.join(",")
        ));
        self
    }

    /// Write `plan.json` and `plan.jsonl` into `out`.
    pub fn write(&self, out: &OutDir) -> Result<()> {
        // A report merged from an earlier plan would look complete beside
        // this one while its jobs run (or after they are killed): it goes
        // first, and `merge` writes the new one last.
        for stale in REPORT_FILES {
            let p = out.join(stale);
            if p.is_file() {
                std::fs::remove_file(&p)
                    .with_context(|| format!("cannot remove the earlier {}", p.display()))?;
                eprintln!(
                    "reproduce: removed the earlier {} (a new plan starts)",
                    p.display()
                );
            }
        }
        let mut lines = Vec::new();
        for j in &self.jobs {
            serde_json::to_writer(&mut lines, j).context("cannot serialise a job")?;
            lines.push(b'\n');
        }
        out.write_bytes("plan.jsonl", &lines)?;
        out.write_json("plan.json", &self.header)?;
        Ok(())
    }

    /// Read a plan written by [`Plan::write`]; errors name the file and line.
    pub fn read(dir: &Path) -> Result<Self> {
        let hp = dir.join("plan.json");
        let text = std::fs::read_to_string(&hp).with_context(|| {
            format!(
                "cannot read {} (write a plan with `headway sweep plan --out {}`)",
                hp.display(),
                dir.display()
            )
        })?;
        let header: PlanHeader = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a plan header", hp.display()))?;
        let jp = dir.join("plan.jsonl");
        let text = std::fs::read_to_string(&jp)
            .with_context(|| format!("cannot read {}", jp.display()))?;
        let mut jobs = Vec::new();
        for (i, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let job: Job = serde_json::from_str(line)
                .with_context(|| format!("{}, line {}: not a job", jp.display(), i + 1))?;
            ensure!(
                job.index == jobs.len(),
                "{}, line {}: job index {} out of order (expected {})",
                jp.display(),
                i + 1,
                job.index,
                jobs.len()
            );
            jobs.push(job);
        }
        ensure!(
            jobs.len() == header.jobs,
            "{} lists {} jobs but {} says {}",
            jp.display(),
            jobs.len(),
            hp.display(),
            header.jobs
        );
        Ok(Self { header, jobs })
    }

    /// A fingerprint of the plan (FNV-1a 64 over its JSON), stored in every
    /// result so that a merge never mixes results of two plans.
    pub fn fingerprint(&self) -> String {
        let mut bytes = serde_json::to_vec(&self.header).unwrap_or_default();
        for j in &self.jobs {
            bytes.extend(serde_json::to_vec(j).unwrap_or_default());
        }
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        format!("{h:016x}")
    }
}

/// A shard `I/N` (`0 ≤ I < N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, from 0.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// The whole plan as one shard.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Whether job `index` belongs to this shard (round robin).
    pub fn owns(&self, index: usize) -> bool {
        index % self.count == self.index
    }
}

/// Parse `--shard I/N`.
///
/// ```
/// use headway_report::commands::reproduce::{parse_shard, Shard};
/// assert_eq!(parse_shard("2/3"), Ok(Shard { index: 2, count: 3 }));
/// assert!(parse_shard("3/3").is_err());
/// assert!(parse_shard("x").is_err());
/// ```
pub fn parse_shard(s: &str) -> std::result::Result<Shard, String> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| format!("`{s}` is not `I/N` (e.g. 0/4)"))?;
    let index: usize = i
        .trim()
        .parse()
        .map_err(|_| format!("shard index `{i}` is not a whole number"))?;
    let count: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("shard count `{n}` is not a whole number"))?;
    if count == 0 || index >= count {
        return Err(format!(
            "shard {index}/{count}: need 0 <= I < N (Slurm: --shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT with --array=0-(N-1))"
        ));
    }
    Ok(Shard { index, count })
}

/// Check the plan's drivers can be built here (used by `sweep run`).
pub fn policy_path(header: &PlanHeader, driver: Driver) -> Result<Option<PathBuf>> {
    let dir = PathBuf::from(&header.policy_dir);
    Ok(match driver {
        Driver::Idm => None,
        Driver::Td3 => {
            if header.td3.is_none() {
                bail!("the plan has no float policy");
            }
            Some(dir.join("actor.json"))
        }
        Driver::Firmware => {
            if header.firmware.is_none() {
                bail!("the plan has no firmware policy");
            }
            Some(dir.join("policy.hwp"))
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_plan_removes_the_report_of_the_old_one() {
        let dir = tempfile::tempdir().unwrap();
        let out = OutDir::create(dir.path()).unwrap();
        for f in REPORT_FILES {
            std::fs::write(out.join(f), "from the previous plan").unwrap();
        }
        std::fs::write(out.join("keep.txt"), "other files stay").unwrap();
        let plan = Plan::new(&PlanRequest {
            seeds: 1,
            quick: true,
            followers: Some(2),
            only: vec!["fuel-idm".into()],
            policy_dir: policy_dir(None).unwrap(),
            data: None,
        })
        .unwrap();
        plan.write(&out).unwrap();
        for f in REPORT_FILES {
            assert!(!out.join(f).exists(), "{f} outlived the new plan");
        }
        assert!(out.join("plan.json").is_file() && out.join("keep.txt").is_file());
    }
}
