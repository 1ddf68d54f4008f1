//! `headway characterize --policy P [--quick] --out DIR`: the controller's
//! steady state, approach, fast-leader and string-stability figures
//! (`docs/science.md` §9, [`headway_sim::characterize`]), with IDM beside it,
//! judged against the project's bounds (§9.7).
//!
//! Writes into `DIR`:
//! - `characterize.json`: `steady`, `approach`, `overspeed`, `string`,
//!   `frequency`, `checks` (§9.7 line by line, each with its measured
//!   figure), `idm` (the baseline: its analytic equilibrium gaps, its
//!   platoons and its analytic string-stability margin), `comparison` (with
//!   a `compare` file), the run's inputs (`run`, `policy`, `radar`);
//! - `steady.csv`, `approach.csv`, `overspeed.csv`, `string.csv`,
//!   `string_vehicles.csv`, `frequency.csv`;
//! - figures (PNG + SVG): `settled_gap` (settled gap against speed per T:
//!   the controller, S*, IDM's equilibrium), `approach` (gap against time),
//!   `overspeed_speed` and `overspeed_gap` (behind the 30-then-20 m/s
//!   leader), `string_peaks` (peak speed deviation against vehicle index,
//!   the controller and IDM), `frequency_gain` (largest gain against ω);
//! - `summary.txt`: the checks, pass or fail, with the measured figures,
//!   and the platoons beside IDM's.
//!
//! Everything is computed before the folder is touched, and
//! `characterize.json` is written last. The float and the firmware
//! controller see the same radar ([`headway_sim::sensor`]); IDM, the human
//! driver, sees the leader at any distance.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use super::models::IdmSet;
use super::policy_file::PolicyFile;
use crate::plot::{xy_chart, ChartSpec, Rgb, Series, SeriesStyle, PALETTE};
use headway_io::output::{OutDir, RunInfo};
use headway_sim::characterize::string::{idm_partials, string_stability, string_stability_margin};
use headway_sim::characterize::{
    characterize, s_star, Characterization, CharacterizeConfig, FrequencyRow, ModelFactory,
    StringRow,
};
use headway_sim::models::idm::{equilibrium_gap, Idm, IdmParams};
use headway_sim::models::{CarFollowingModel, PolicyInfo};
use headway_sim::sensor::{NoTarget, Radar, RadarConfig};

/// What `headway characterize` runs.
///
/// ```
/// use headway_report::commands::characterize::CharacterizeOptions;
/// let o = CharacterizeOptions::new(true);
/// assert_eq!(o.config.steady.speeds_mps.len(), 5);
/// assert!(o.compare.is_none());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CharacterizeOptions {
    /// The grid and the bounds (`CharacterizeConfig::quick` for `--quick`).
    pub config: CharacterizeConfig,
    /// Whether the grid is `--quick`'s (recorded in the JSON).
    pub quick: bool,
    /// Where the config came from, if a file (recorded in the JSON).
    pub config_file: Option<PathBuf>,
    /// IDM parameter set of the IDM baseline (and of `--policy idm`).
    pub idm_set: IdmSet,
    /// Another run's `characterize.json` to compare with row by row.
    pub compare: Option<PathBuf>,
}

impl CharacterizeOptions {
    /// The full grid or `--quick`'s, the spec's IDM, no comparison
    /// ([`CharacterizeOptions`] has an example).
    pub fn new(quick: bool) -> Self {
        Self {
            config: if quick {
                CharacterizeConfig::quick()
            } else {
                CharacterizeConfig::default()
            },
            quick,
            config_file: None,
            idm_set: IdmSet::Spec,
            compare: None,
        }
    }
}

/// Read a characterisation config from JSON (any subset of the fields of
/// [`CharacterizeConfig`]; the others keep their defaults) and check it.
/// Errors name the file and the field.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("c.json");
/// std::fs::write(&p, r#"{"steady": {"window_s": 900.0}}"#).unwrap();
/// let e = headway_report::commands::characterize::read_config(&p).unwrap_err();
/// assert!(format!("{e:#}").contains("c.json") && format!("{e:#}").contains("steady.window_s"));
/// ```
pub fn read_config(path: &Path) -> Result<CharacterizeConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the characterize config {}", path.display()))?;
    let c: CharacterizeConfig = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a characterize config", path.display()))?;
    c.validate()
        .with_context(|| format!("invalid characterize config in {}", path.display()))?;
    Ok(c)
}

/// IDM beside the controller ([`idm_baseline`] has an example).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct IdmBaseline {
    /// The IDM parameters.
    pub params: IdmParams,
    /// IDM's analytic equilibrium gap per steady (T, v), m.
    pub equilibrium: Vec<IdmEquilibrium>,
    /// IDM's braking platoons.
    pub string: Vec<StringRow>,
    /// IDM's frequency responses.
    pub frequency: Vec<FrequencyRow>,
    /// IDM's analytic margin per platoon (T, v).
    pub criterion: Vec<IdmCriterion>,
}

/// IDM's analytic equilibrium at one (T, v).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct IdmEquilibrium {
    /// T, s.
    pub time_gap_s: f64,
    /// v, m/s.
    pub speed_mps: f64,
    /// `models::idm::equilibrium_gap`, m.
    pub gap_m: f64,
}

/// IDM's linear string-stability margin at one (T, v).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct IdmCriterion {
    /// T, s.
    pub time_gap_s: f64,
    /// v, m/s.
    pub speed_mps: f64,
    /// `f_v²/2 − f_dv f_v − f_s` (Δv = v_leader − v), 1/s².
    pub margin: f64,
    /// margin ≥ 0.
    pub stable: bool,
}

/// Settled gaps of this run against another's (`--compare`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Comparison {
    /// The other characterize.json.
    pub other: String,
    /// Its policy.
    pub other_policy: PolicyInfo,
    /// Steady rows in both.
    pub rows: usize,
    /// Largest |gap − other gap| / other gap over them.
    pub max_rel_gap_diff: f64,
    /// The steady rows that differ by more than 1 %, in words.
    pub over_one_percent: Vec<String>,
    /// Approach rows whose reach time differs by more than 1 s or that reach in one run only.
    pub approach_diffs: Vec<String>,
    /// Platoons whose stability verdict differs.
    pub string_diffs: Vec<String>,
}

/// What `characterize.json` holds ([`characterize_to`] has an example).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CharacterizeReport {
    /// Provenance (the config in full).
    pub run: RunInfo,
    /// The controller.
    pub policy: PolicyInfo,
    /// The radar the float and firmware controllers see (`None`: IDM, none).
    pub radar: Option<RadarConfig>,
    /// Wall-clock time of the measures, s.
    pub wall_s: f64,
    /// The measures.
    #[serde(flatten)]
    pub result: Characterization,
    /// IDM beside it.
    pub idm: IdmBaseline,
    /// Against another run (`--compare`).
    pub comparison: Option<Comparison>,
}

/// A factory of `policy`'s model behind `radar` (`None`, and always for
/// IDM: the leader seen at any distance). The float policy is given the
/// firmware's virtual leader beyond the radar's range, the firmware a
/// `no target` frame ([`headway_sim::sensor`]).
///
/// ```
/// use headway_report::commands::{characterize::model_factory, models::IdmSet, policy_file::PolicyFile};
/// let idm = PolicyFile::Idm(IdmSet::Spec);
/// let f = model_factory(&idm, Some(Default::default()));
/// assert_eq!(f().unwrap().name(), "idm");
/// ```
pub fn model_factory<'a>(
    policy: &'a PolicyFile,
    radar: Option<RadarConfig>,
) -> impl Fn() -> Result<Box<dyn CarFollowingModel + 'a>> + Sync + 'a {
    move || {
        let m = policy.model()?;
        Ok(match (radar, policy) {
            (None, _) | (_, PolicyFile::Idm(_)) => m,
            (Some(r), PolicyFile::Firmware { .. }) => Box::new(Radar::new(m, r, NoTarget::Signal)),
            (Some(r), PolicyFile::Float { .. } | PolicyFile::Reference(_)) => {
                Box::new(Radar::new(m, r, NoTarget::Substitute))
            }
        })
    }
}

/// IDM's figures under `cfg` (the platoons simulated, the rest analytic).
///
/// ```
/// use headway_report::commands::{characterize::idm_baseline, models::IdmSet};
/// let mut cfg = headway_sim::characterize::CharacterizeConfig::quick();
/// (cfg.string.speeds_mps, cfg.string.time_gaps_s, cfg.string.followers) = (vec![10.0], vec![1.0], 3);
/// let b = idm_baseline(IdmSet::Spec, &cfg).unwrap();
/// // The spec's IDM at 10 m/s and T = 1 s is string unstable by the linear criterion.
/// assert!(!b.criterion[0].stable && b.equilibrium.len() == 15);
/// ```
pub fn idm_baseline(set: IdmSet, cfg: &CharacterizeConfig) -> Result<IdmBaseline> {
    let params = set.params();
    let f = move || -> Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Idm::new(params)?)) };
    let (string, frequency) = string_stability(&f, cfg).context("IDM's platoons")?;
    Ok(idm_baseline_of(set, cfg, string, frequency))
}

/// The baseline of `set` with its platoons already run.
fn idm_baseline_of(
    set: IdmSet,
    cfg: &CharacterizeConfig,
    string: Vec<StringRow>,
    frequency: Vec<FrequencyRow>,
) -> IdmBaseline {
    let params = set.params();
    let equilibrium = cfg
        .steady
        .time_gaps_s
        .iter()
        .flat_map(|&t| {
            cfg.steady.speeds_mps.iter().map(move |&v| IdmEquilibrium {
                time_gap_s: t,
                speed_mps: v,
                gap_m: equilibrium_gap(&params, v, t),
            })
        })
        .collect();
    let criterion = cfg
        .string
        .time_gaps_s
        .iter()
        .flat_map(|&t| {
            cfg.string.speeds_mps.iter().map(move |&v| {
                let margin = string_stability_margin(&idm_partials(&params, v, t));
                IdmCriterion {
                    time_gap_s: t,
                    speed_mps: v,
                    margin,
                    stable: margin >= 0.0,
                }
            })
        })
        .collect();
    IdmBaseline {
        params,
        equilibrium,
        string,
        frequency,
        criterion,
    }
}

/// Compare `mine` with the characterize.json at `path` (errors name the
/// file; `tests/characterize.rs` compares a run with itself).
pub fn compare(mine: &Characterization, path: &Path) -> Result<Comparison> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--compare: cannot read {}", path.display()))?;
    let other: CharacterizeReport = serde_json::from_str(&text)
        .with_context(|| format!("--compare {}: not a characterize.json", path.display()))?;
    let key = |t: f64, v: f64, f: f64| {
        (
            (t * 1000.0).round() as i64,
            (v * 1000.0).round() as i64,
            (f * 1000.0).round() as i64,
        )
    };
    let (mut rows, mut max_rel) = (0usize, 0.0f64);
    let mut over = Vec::new();
    for a in &mine.steady {
        let k = key(a.time_gap_s, a.speed_mps, a.start_factor);
        let Some(b) = other
            .result
            .steady
            .iter()
            .find(|b| key(b.time_gap_s, b.speed_mps, b.start_factor) == k)
        else {
            continue;
        };
        rows += 1;
        let rel = (a.settled_gap_m - b.settled_gap_m).abs() / b.settled_gap_m.abs().max(1e-9);
        max_rel = max_rel.max(rel);
        if rel > 0.01 {
            over.push(format!(
                "T {} s, v {} m/s, start {}·S*: {:.2} m against {:.2} m ({:+.1} %)",
                a.time_gap_s,
                a.speed_mps,
                a.start_factor,
                a.settled_gap_m,
                b.settled_gap_m,
                100.0 * (a.settled_gap_m - b.settled_gap_m) / b.settled_gap_m
            ));
        }
    }
    let mut approach_diffs = Vec::new();
    for a in &mine.approach {
        let k = key(a.time_gap_s, a.leader_mps, a.gap0_m);
        let Some(b) = other.result.approach.iter().find(|b| {
            key(b.time_gap_s, b.leader_mps, b.gap0_m) == k && b.follower_mps == a.follower_mps
        }) else {
            continue;
        };
        let differ = match (a.reach_s, b.reach_s) {
            (Some(x), Some(y)) => (x - y).abs() > 1.0,
            (None, None) => false,
            _ => true,
        };
        if differ {
            approach_diffs.push(format!(
                "T {} s, leader {} m/s, follower {} m/s from {} m: reach {:?} s against {:?} s",
                a.time_gap_s, a.leader_mps, a.follower_mps, a.gap0_m, a.reach_s, b.reach_s
            ));
        }
    }
    let mut string_diffs = Vec::new();
    for a in &mine.string {
        if let Some(b) = other
            .result
            .string
            .iter()
            .find(|b| b.time_gap_s == a.time_gap_s && b.speed_mps == a.speed_mps)
        {
            if a.stable != b.stable {
                string_diffs.push(format!(
                    "T {} s, v {} m/s: stable {} (peak ratio {:.4}) against {} ({:.4})",
                    a.time_gap_s,
                    a.speed_mps,
                    a.stable,
                    a.max_peak_ratio,
                    b.stable,
                    b.max_peak_ratio
                ));
            }
        }
    }
    Ok(Comparison {
        other: path.display().to_string(),
        other_policy: other.policy,
        rows,
        max_rel_gap_diff: max_rel,
        over_one_percent: over,
        approach_diffs,
        string_diffs,
    })
}

/// Characterise `policy` (named `policy_name` in errors) under `opts` and
/// write every output into `out` (see the module doc).
///
/// ```
/// use headway_report::commands::characterize::{characterize_to, summary_text, CharacterizeOptions};
/// use headway_report::commands::{models::IdmSet, policy_file::PolicyFile};
/// let dir = tempfile::tempdir().unwrap();
/// let mut o = CharacterizeOptions::new(true);
/// (o.config.steady.speeds_mps, o.config.steady.time_gaps_s) = (vec![10.0], vec![1.5]);
/// (o.config.approach.time_gaps_s, o.config.overspeed.time_gaps_s) = (vec![1.5], vec![1.5]);
/// (o.config.string.speeds_mps, o.config.string.time_gaps_s) = (vec![20.0], vec![1.5]);
/// (o.config.string.followers, o.config.string.frequencies_rad_s) = (3, vec![0.5]);
/// let r = characterize_to(&PolicyFile::Idm(IdmSet::Spec), "idm", &o, dir.path()).unwrap();
/// assert!(dir.path().join("characterize.json").exists());
/// assert!(summary_text(&r).contains("[pass] no collision"));
/// ```
pub fn characterize_to(
    policy: &PolicyFile,
    policy_name: &str,
    opts: &CharacterizeOptions,
    out: &Path,
) -> Result<CharacterizeReport> {
    let cfg = &opts.config;
    cfg.validate().context("invalid characterize config")?;
    let radar = (!matches!(policy, PolicyFile::Idm(_))).then_some(cfg.radar);
    let t0 = std::time::Instant::now();
    let f = model_factory(policy, radar);
    let f: &ModelFactory<'_> = &f;
    let result = characterize(f, cfg).with_context(|| format!("characterising {policy_name}"))?;
    // IDM as the policy: its platoons are the baseline's, run once.
    let idm = match policy {
        PolicyFile::Idm(set) if *set == opts.idm_set => idm_baseline_of(
            opts.idm_set,
            cfg,
            result.string.clone(),
            result.frequency.clone(),
        ),
        _ => idm_baseline(opts.idm_set, cfg)?,
    };
    let comparison = opts
        .compare
        .as_deref()
        .map(|p| compare(&result, p))
        .transpose()?;
    let report = CharacterizeReport {
        run: RunInfo::new(
            "characterize",
            None,
            serde_json::json!({ "policy": policy_name, "idm_set": opts.idm_set, "quick": opts.quick,
                "config_file": opts.config_file.as_ref().map(|p| p.display().to_string()),
                "compare": opts.compare.as_ref().map(|p| p.display().to_string()),
                "characterize": cfg, "radar": radar }),
        ),
        policy: policy.info(),
        radar,
        wall_s: t0.elapsed().as_secs_f64(),
        result,
        idm,
        comparison,
    };
    let out = OutDir::create(out)?;
    write_outputs(&out, &report)?;
    Ok(report)
}

/// The §9.7 checks that `--check` (and `cargo xtask test`) require: steady
/// gap, no limit cycle, string stability (L2 and peak), no collision. Returns the ones
/// that fail, in words.
///
/// ```
/// use headway_report::commands::characterize::failed_required_checks;
/// use headway_sim::characterize::{Check, Checks};
/// let ok = Check { what: "x".into(), holds: true, rows: 1, measured: String::new(), failures: vec![] };
/// let bad = Check { holds: false, ..ok.clone() };
/// let c = Checks { steady_gap: bad, steady_limit_cycle: ok.clone(), approach: ok.clone(),
///     overspeed: ok.clone(), string: ok.clone(), string_peak: ok.clone(), collisions: ok };
/// assert_eq!(failed_required_checks(&c).len(), 1);
/// ```
pub fn failed_required_checks(c: &headway_sim::characterize::Checks) -> Vec<String> {
    [
        &c.steady_gap,
        &c.steady_limit_cycle,
        &c.string,
        &c.string_peak,
        &c.collisions,
    ]
    .iter()
    .filter(|c| !c.holds)
    .map(|c| format!("{} ({})", c.what, c.measured))
    .collect()
}

/// The text summary (also `summary.txt`; [`characterize_to`] has an example): each check of `docs/science.md`
/// §9.7 pass or fail with its measured figure and its first failures, the
/// steady-state error at each (T, v), the approaches, and the platoons
/// beside IDM's (simulated and analytic verdicts).
pub fn summary_text(r: &CharacterizeReport) -> String {
    let res = &r.result;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "characterize {} ({}), {:.2} s",
        r.policy.path.as_deref().unwrap_or(r.policy.kind.as_str()),
        r.policy.kind,
        r.wall_s
    );
    for c in res.checks.all() {
        let _ = writeln!(
            s,
            "  [{}] {}: {} ({} rows{})",
            if c.holds { "pass" } else { "FAIL" },
            c.what,
            c.measured,
            c.rows,
            if c.failures.is_empty() {
                String::new()
            } else {
                format!(", {} failing", c.failures.len())
            }
        );
        for f in c.failures.iter().take(4) {
            let _ = writeln!(s, "        {f}");
        }
        if c.failures.len() > 4 {
            let _ = writeln!(
                s,
                "        ... ({} more in characterize.json)",
                c.failures.len() - 4
            );
        }
    }
    let _ = writeln!(
        s,
        "  steady state: settled gap - S* (m), start 0.7 / 1.3 S*"
    );
    let mut ts: Vec<f64> = res.steady.iter().map(|x| x.time_gap_s).collect();
    ts.dedup();
    for t in ts {
        let mut line = format!("    T {t:<4} s:");
        for x in res.steady.iter().filter(|x| x.time_gap_s == t) {
            if x.start_factor < 1.0 {
                let _ = write!(line, "  v {}: {:+.1}", x.speed_mps, x.error_m);
            } else {
                let _ = write!(line, " / {:+.1}", x.error_m);
            }
        }
        let _ = writeln!(s, "{line}");
    }
    let _ = writeln!(s, "  approach:");
    for a in &res.approach {
        let _ = writeln!(
            s,
            "    T {} s, {} m/s behind {} m/s from {} m: reach {}, peak decel {:.2} m/s², min TTC {}, final gap {:.1} m (S* {:.1} m)",
            a.time_gap_s,
            a.follower_mps,
            a.leader_mps,
            a.gap0_m,
            a.reach_s.map_or("never".into(), |t| format!("{t:.1} s")),
            a.peak_decel_mps2,
            a.min_ttc_s.map_or("-".into(), |t| format!("{t:.1} s")),
            a.final_gap_m,
            a.s_star_m
        );
    }
    let _ = writeln!(
        s,
        "  string stability (braking platoon; IDM beside it, simulated / analytic):"
    );
    for x in &res.string {
        let idm = r
            .idm
            .string
            .iter()
            .find(|b| b.time_gap_s == x.time_gap_s && b.speed_mps == x.speed_mps);
        let crit = r
            .idm
            .criterion
            .iter()
            .find(|b| b.time_gap_s == x.time_gap_s && b.speed_mps == x.speed_mps);
        let _ = writeln!(
            s,
            "    T {} s, v {} m/s: peak ratio {:.4}, L2 ratio {:.4}, max gain {}, {}   | IDM: peak ratio {}, {}, analytic margin {}",
            x.time_gap_s,
            x.speed_mps,
            x.max_peak_ratio,
            x.max_l2_ratio,
            x.max_gain.map_or("-".into(), |g| format!("{g:.4}")),
            if x.stable { "stable" } else { "UNSTABLE" },
            idm.map_or("-".into(), |b| format!("{:.4}", b.max_peak_ratio)),
            idm.map_or("-", |b| if b.stable { "stable" } else { "unstable" }),
            crit.map_or("-".into(), |c| format!("{:+.4} ({})", c.margin, if c.stable { "stable" } else { "unstable" })),
        );
    }
    if let Some(c) = &r.comparison {
        let _ = writeln!(
            s,
            "  against {}: {} steady rows, max gap difference {:.2} %, {} over 1 %, {} approach and {} platoon differences",
            c.other, c.rows, 100.0 * c.max_rel_gap_diff, c.over_one_percent.len(), c.approach_diffs.len(), c.string_diffs.len()
        );
        for d in c.over_one_percent.iter().take(6) {
            let _ = writeln!(s, "        {d}");
        }
    }
    s
}

/// One CSV row of the platoons' per-vehicle figures.
#[derive(Serialize)]
struct VehicleRow {
    model: &'static str,
    time_gap_s: f64,
    speed_mps: f64,
    vehicle: usize,
    peak_dev_mps: f64,
    l2_accel: f64,
}

#[derive(Serialize)]
struct StringCsv {
    model: &'static str,
    time_gap_s: f64,
    speed_mps: f64,
    settled_gap_m: f64,
    max_peak_ratio: f64,
    max_l2_ratio: f64,
    max_gain: Option<f64>,
    stable: bool,
    peak_stable: bool,
    collisions: usize,
}

#[derive(Serialize)]
struct FreqCsv {
    model: &'static str,
    time_gap_s: f64,
    speed_mps: f64,
    omega_rad_s: f64,
    first_gain: f64,
    max_gain: f64,
    mean_gain: f64,
}

fn write_outputs(out: &OutDir, r: &CharacterizeReport) -> Result<()> {
    let res = &r.result;
    out.write_csv("steady.csv", &res.steady)?;
    out.write_csv("approach.csv", &res.approach)?;
    out.write_csv("overspeed.csv", &res.overspeed)?;
    let kind: &'static str = match r.policy.kind.as_str() {
        "idm" => "idm",
        "cth" => "cth",
        "firmware" => "firmware",
        _ => "td3",
    };
    let both = [
        (kind, &res.string, &res.frequency),
        ("idm baseline", &r.idm.string, &r.idm.frequency),
    ];
    let mut st = Vec::new();
    let mut veh = Vec::new();
    let mut fr = Vec::new();
    for (m, s, f) in both {
        for x in s.iter() {
            st.push(StringCsv {
                model: m,
                time_gap_s: x.time_gap_s,
                speed_mps: x.speed_mps,
                settled_gap_m: x.settled_gap_m,
                max_peak_ratio: x.max_peak_ratio,
                max_l2_ratio: x.max_l2_ratio,
                max_gain: x.max_gain,
                stable: x.stable,
                peak_stable: x.peak_stable,
                collisions: x.collisions,
            });
            for (i, (p, l)) in x.peak_dev_mps.iter().zip(&x.l2_accel).enumerate() {
                veh.push(VehicleRow {
                    model: m,
                    time_gap_s: x.time_gap_s,
                    speed_mps: x.speed_mps,
                    vehicle: i,
                    peak_dev_mps: *p,
                    l2_accel: *l,
                });
            }
        }
        for x in f.iter() {
            fr.push(FreqCsv {
                model: m,
                time_gap_s: x.time_gap_s,
                speed_mps: x.speed_mps,
                omega_rad_s: x.omega_rad_s,
                first_gain: x.first_gain,
                max_gain: x.max_gain,
                mean_gain: x.mean_gain,
            });
        }
    }
    out.write_csv("string.csv", &st)?;
    out.write_csv("string_vehicles.csv", &veh)?;
    out.write_csv("frequency.csv", &fr)?;
    plots(out, r, kind)?;
    out.write_bytes("summary.txt", summary_text(r).as_bytes())?;
    out.write_json("characterize.json", r)?;
    Ok(())
}

fn color(i: usize) -> Rgb {
    PALETTE[i % PALETTE.len()]
}

fn lighter(c: Rgb) -> Rgb {
    let l = |x: u8| x + (255 - x) / 2;
    (l(c.0), l(c.1), l(c.2))
}

/// `y[k]` against `k` (vehicle index, or seconds for the 1 s traces).
fn indexed(y: &[f64]) -> Vec<(f64, f64)> {
    y.iter().enumerate().map(|(k, &v)| (k as f64, v)).collect()
}

/// The controller's series (line and points) and IDM's (a lighter line) in
/// colour `i`.
fn beside_idm(
    i: usize,
    kind: &str,
    idm: &str,
    mine: Vec<(f64, f64)>,
    theirs: Vec<(f64, f64)>,
) -> [Series; 2] {
    let c = color(i);
    [
        Series {
            style: SeriesStyle::LineAndPoints,
            ..Series::line(kind, mine)
        }
        .with_color(c),
        Series::line(idm, theirs).with_color(lighter(c)),
    ]
}

/// One line per named trace against time (a sample a second).
fn trace_chart(
    out: &OutDir,
    stem: &str,
    spec: &ChartSpec,
    traces: &[(String, &[f64])],
) -> Result<()> {
    let s: Vec<Series> = traces
        .iter()
        .enumerate()
        .map(|(i, (name, y))| Series::line(name, indexed(y)).with_color(color(i)))
        .collect();
    xy_chart(out, stem, spec, &s)?;
    Ok(())
}

fn plots(out: &OutDir, r: &CharacterizeReport, kind: &str) -> Result<()> {
    let res = &r.result;
    let cfg = &r.run.config["characterize"];
    let cfg: CharacterizeConfig =
        serde_json::from_value(cfg.clone()).context("the run's config")?;
    // Settled gap against speed, per T: the controller, S*, IDM's equilibrium.
    // The axis ends at twice the largest IDM equilibrium; runs that fell
    // back further are counted in the title (their gaps are in steady.csv).
    let cap = 2.0
        * r.idm
            .equilibrium
            .iter()
            .map(|e| e.gap_m)
            .fold(cfg.min_gap_m, f64::max);
    let beyond = res
        .steady
        .iter()
        .filter(|x| x.settled_gap_m.is_nan() || x.settled_gap_m > cap)
        .count();
    let mut s = Vec::new();
    for (i, &t) in cfg.steady.time_gaps_s.iter().enumerate() {
        let c = color(i);
        let pts: Vec<(f64, f64)> = res
            .steady
            .iter()
            .filter(|x| x.time_gap_s == t && x.settled_gap_m <= cap)
            .map(|x| (x.speed_mps, x.settled_gap_m))
            .collect();
        s.push(Series::scatter(&format!("{kind} T = {t} s"), pts).with_color(c));
        let star: Vec<(f64, f64)> = cfg
            .steady
            .speeds_mps
            .iter()
            .map(|&v| (v, s_star(cfg.min_gap_m, v, t)))
            .collect();
        s.push(Series::line(&format!("S* T = {t} s"), star).with_color(c));
        let idm: Vec<(f64, f64)> = r
            .idm
            .equilibrium
            .iter()
            .filter(|e| e.time_gap_s == t)
            .map(|e| (e.speed_mps, e.gap_m))
            .collect();
        s.push(
            Series {
                style: SeriesStyle::LineAndPoints,
                ..Series::line(&format!("IDM equilibrium T = {t} s"), idm)
            }
            .with_color(lighter(c)),
        );
    }
    xy_chart(
        out,
        "settled_gap",
        &ChartSpec {
            y_range: Some((0.0, cap)),
            ..ChartSpec::new(
                "Settled gap behind a constant-speed leader",
                &if beyond > 0 {
                    format!(
                        "leader speed (m/s); {beyond} runs settled beyond {cap:.0} m, not shown"
                    )
                } else {
                    "leader speed (m/s)".into()
                },
                &format!(
                    "settled gap, mean of the last {} s (m)",
                    cfg.steady.window_s
                ),
            )
        },
        &s,
    )?;
    // Approach: gap against time.
    let named: Vec<(String, &[f64])> = res
        .approach
        .iter()
        .zip(&res.approach_traces)
        .map(|(a, tr)| {
            (
                format!(
                    "T {} s, {} m/s behind {} m/s from {} m",
                    a.time_gap_s, a.follower_mps, a.leader_mps, a.gap0_m
                ),
                tr.gap_m.as_slice(),
            )
        })
        .collect();
    trace_chart(
        out,
        "approach",
        &ChartSpec::new("Approach to a far or faster leader", "time (s)", "gap (m)"),
        &named,
    )?;
    // The leader above v_lim: speed and gap against time.
    let o = &cfg.overspeed;
    let title = format!(
        "Leader at {} m/s for {} s, then {} m/s",
        o.fast_mps, o.fast_s, o.slow_mps
    );
    for (stem, what, unit, speed) in [
        ("overspeed_speed", "follower speed", "speed (m/s)", true),
        ("overspeed_gap", "gap", "gap (m)", false),
    ] {
        let named: Vec<(String, &[f64])> = res
            .overspeed_traces
            .iter()
            .map(|tr| {
                let y = if speed { &tr.speed_mps } else { &tr.gap_m };
                (format!("{what}, T = {} s", tr.time_gap_s), y.as_slice())
            })
            .collect();
        trace_chart(
            out,
            stem,
            &ChartSpec::new(&format!("{title}: {what}"), "time (s)", unit),
            &named,
        )?;
    }
    // Peak speed deviation against vehicle index, beside IDM's.
    let mut s = Vec::new();
    for (i, (a, b)) in res.string.iter().zip(&r.idm.string).enumerate() {
        let label = format!("v {} m/s, T {} s", a.speed_mps, a.time_gap_s);
        s.extend(beside_idm(
            i,
            &format!("{kind} {label}"),
            &format!("IDM {label}"),
            indexed(&a.peak_dev_mps),
            indexed(&b.peak_dev_mps),
        ));
    }
    xy_chart(
        out,
        "string_peaks",
        &ChartSpec::new(
            &format!(
                "Leader brakes at {} m/s² for {} s: peak speed deviation",
                cfg.string.brake_mps2, cfg.string.brake_s
            ),
            "vehicle (0 = leader)",
            "peak speed deviation (m/s)",
        ),
        &s,
    )?;
    // The largest gain over the platoon against ω, beside IDM's.
    let pts = |rows: &[FrequencyRow], t: f64, v: f64| -> Vec<(f64, f64)> {
        rows.iter()
            .filter(|f| f.time_gap_s == t && f.speed_mps == v)
            .map(|f| (f.omega_rad_s, f.max_gain))
            .collect()
    };
    let mut s = Vec::new();
    for (i, a) in res.string.iter().enumerate() {
        let (t, v) = (a.time_gap_s, a.speed_mps);
        let label = format!("v {v} m/s, T {t} s");
        s.extend(beside_idm(
            i,
            &format!("{kind} {label}"),
            &format!("IDM {label}"),
            pts(&res.frequency, t, v),
            pts(&r.idm.frequency, t, v),
        ));
    }
    xy_chart(
        out,
        "frequency_gain",
        &ChartSpec::new(
            &format!(
                "Leader speed v + {} sin(ωt): largest gain |V_i/V_(i-1)| over the platoon",
                cfg.string.sine_amplitude_mps
            ),
            "ω (rad/s)",
            "max gain (-)",
        ),
        &s,
    )?;
    Ok(())
}
