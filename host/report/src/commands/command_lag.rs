//! `headway command-lag`: the command lag of `docs/science.md` §9.11 for a
//! float policy, and its file, `command_lag.toml`.
//!
//! # The file
//!
//! A policy folder may hold a `command_lag.toml` beside its `actor.json` /
//! `actor.onnx` ([`FILE_NAME`]). The float policy read from that folder is
//! then the network followed by the lag ([`super::policy_file`]), and
//! `headway export` writes the same stages into the blob, so float and
//! firmware are one controller:
//!
//! ```toml
//! # α per range of the desired time gap T (docs/science.md §9.11)
//! [[stage]]
//! up_to_time_gap_s = 1.2
//! alpha = 0.3
//!
//! [[stage]]
//! up_to_time_gap_s = 2.0
//! alpha = 0.2
//! ```
//!
//! # The selection
//!
//! [`select`] characterises the policy with each α of a grid at each time
//! gap of its validated range on the wire's 0.1 s steps (the full grid of
//! `characterize`, restricted to that T), and takes at each T the smallest
//! α from which every larger α of the grid meets every line: the smoothest
//! lag whose neighbours all pass as well. It reads no event file, so the
//! test events stay for measuring the result.

use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use headway_firmware::policy::command_lag::{CommandLagError, NO_LAG_MILLI};
use headway_firmware::policy::{CommandLag, InputRange, LagStage};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::characterize::model_factory;
use super::policy_file::PolicyFile;
use headway_io::output::{OutDir, RunInfo};
use headway_sim::characterize::{characterize, CharacterizeConfig};
use headway_sim::models::command_lag::time_gap_ds;

/// The file of a policy folder that holds its command lag.
///
/// ```
/// assert_eq!(headway_report::commands::command_lag::FILE_NAME, "command_lag.toml");
/// ```
pub const FILE_NAME: &str = "command_lag.toml";

/// The `command_lag.toml` beside the actor at `actor`, if there is one.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let actor = dir.path().join("actor.onnx");
/// assert_eq!(headway_report::commands::command_lag::beside(&actor), None);
/// std::fs::write(dir.path().join("command_lag.toml"), "").unwrap();
/// assert!(headway_report::commands::command_lag::beside(&actor).is_some());
/// ```
pub fn beside(actor: &Path) -> Option<PathBuf> {
    let p = actor.with_file_name(FILE_NAME);
    p.is_file().then_some(p)
}

/// One `[[stage]]` of the file, with where it is.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StageEntry {
    up_to_time_gap_s: toml::Spanned<f64>,
    alpha: toml::Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LagFile {
    #[serde(default)]
    stage: Vec<StageEntry>,
}

/// The 1-based line of byte `at` in `text`.
fn line_of(text: &str, at: usize) -> usize {
    text[..at.min(text.len())].matches('\n').count() + 1
}

/// `value · per_unit` as an integer in `range`, if it is one (within 1e-6).
fn whole(value: f64, per_unit: f64, range: std::ops::RangeInclusive<i64>) -> Option<i64> {
    let x = value * per_unit;
    let r = x.round();
    ((x - r).abs() < 1e-6 && range.contains(&(r as i64))).then_some(r as i64)
}

/// `alpha` in the blob's 1/1000, if it is a multiple of 0.001 in (0, 1].
fn alpha_milli_of(alpha: f64) -> Option<u16> {
    whole(alpha, 1000.0, 1..=i64::from(NO_LAG_MILLI)).map(|a| a as u16)
}

/// Parse a `command_lag.toml`; `path` names the file in errors, which give
/// its line.
///
/// ```
/// use headway_report::commands::command_lag::parse;
/// let lag = parse("[[stage]]\nup_to_time_gap_s = 2.0\nalpha = 0.25\n", "f.toml".as_ref()).unwrap();
/// assert_eq!(lag.alpha_milli(15), 250);
/// let e = parse("[[stage]]\nup_to_time_gap_s = 2.0\nalpha = 1.5\n", "f.toml".as_ref()).unwrap_err();
/// assert!(e.to_string().contains("f.toml line 3"), "{e}");
/// let e = parse("[[stage]]\nup_to_time_gap_s = 1.25\nalpha = 0.5\n", "f.toml".as_ref()).unwrap_err();
/// assert!(e.to_string().contains("line 2") && e.to_string().contains("0.1 s"), "{e}");
/// ```
pub fn parse(text: &str, path: &Path) -> Result<CommandLag> {
    let file: LagFile =
        toml::from_str(text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let mut stages = Vec::new();
    for s in &file.stage {
        let Some(up_to) = whole(*s.up_to_time_gap_s.get_ref(), 10.0, 0..=255) else {
            bail!(
                "{} line {}: up_to_time_gap_s = {} is not on the wire's 0.1 s steps in [0, 25.5] s",
                path.display(),
                line_of(text, s.up_to_time_gap_s.span().start),
                s.up_to_time_gap_s.get_ref()
            );
        };
        let Some(alpha_milli) = alpha_milli_of(*s.alpha.get_ref()) else {
            bail!(
                "{} line {}: alpha = {} must be a multiple of 0.001 in (0, 1]",
                path.display(),
                line_of(text, s.alpha.span().start),
                s.alpha.get_ref()
            );
        };
        stages.push(LagStage {
            up_to_time_gap_ds: up_to as u8,
            alpha_milli,
        });
    }
    CommandLag::from_stages(&stages).map_err(|e| {
        let stage = match e {
            CommandLagError::Alpha { stage } => file.stage.get(stage).map(|s| s.alpha.span()),
            CommandLagError::NotAscending { stage } => {
                file.stage.get(stage).map(|s| s.up_to_time_gap_s.span())
            }
            _ => None,
        };
        match stage {
            Some(span) => {
                anyhow::anyhow!("{} line {}: {e}", path.display(), line_of(text, span.start))
            }
            None => anyhow::anyhow!("{}: {e}", path.display()),
        }
    })
}

/// Read the `command_lag.toml` at `path`.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("command_lag.toml");
/// std::fs::write(&p, "[[stage]]\nup_to_time_gap_s = 1.5\nalpha = 0.5\n[[stage]]\nup_to_time_gap_s = 1.5\nalpha = 0.2\n").unwrap();
/// let e = headway_report::commands::command_lag::read(&p).unwrap_err().to_string();
/// assert!(e.contains("command_lag.toml line 5") && e.contains("not above"), "{e}");
/// ```
pub fn read(path: &Path) -> Result<CommandLag> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse(&text, path)
}

/// `lag` as the text of a `command_lag.toml`, under a comment `header`
/// (one line per `\n`).
///
/// ```
/// use headway_report::commands::command_lag::{parse, to_toml};
/// use headway_firmware::policy::{CommandLag, LagStage};
/// let lag = CommandLag::from_stages(&[LagStage { up_to_time_gap_ds: 12, alpha_milli: 300 },
///     LagStage { up_to_time_gap_ds: 20, alpha_milli: 200 }]).unwrap();
/// assert_eq!(parse(&to_toml(&lag, "a\nb"), "x".as_ref()).unwrap(), lag);
/// ```
pub fn to_toml(lag: &CommandLag, header: &str) -> String {
    let mut s: String = header.lines().map(|l| format!("# {l}\n")).collect();
    for st in &lag.stages {
        s.push_str(&format!(
            "\n[[stage]]\nup_to_time_gap_s = {:.1}\nalpha = {}\n",
            st.up_to_time_gap_s(),
            st.alpha()
        ));
    }
    s
}

/// `lag` for the JSON outputs: the stages in s and shares.
///
/// ```
/// let v = headway_report::commands::command_lag::describe(&Default::default());
/// assert_eq!(v, serde_json::json!([]));
/// ```
pub fn describe(lag: &CommandLag) -> serde_json::Value {
    lag.stages
        .iter()
        .map(
            |s| serde_json::json!({ "up_to_time_gap_s": s.up_to_time_gap_s(), "alpha": s.alpha() }),
        )
        .collect()
}

/// The grid of α [`select`] tries: 0.10, 0.15, …, 1.00.
///
/// ```
/// let a = headway_report::commands::command_lag::default_alphas();
/// assert_eq!((a.len(), a[0], a[18]), (19, 0.1, 1.0));
/// ```
pub fn default_alphas() -> Vec<f64> {
    (2..=20).map(|k| f64::from(k) / 20.0).collect()
}

/// One α at one time gap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Desired time gap T, s.
    pub time_gap_s: f64,
    /// α.
    pub alpha: f64,
    /// Whether every line of `characterize` holds.
    pub meets_every_line: bool,
    /// The lines that fail.
    pub failed: Vec<String>,
}

/// What [`select`] chose at one time gap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Choice {
    /// Desired time gap T, s.
    pub time_gap_s: f64,
    /// The chosen α (1 when no α of the grid meets every line, not even 1).
    pub alpha: f64,
    /// Whether the chosen α meets every line.
    pub meets_every_line: bool,
}

/// The result of [`select`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// Per time gap, ascending.
    pub choices: Vec<Choice>,
    /// Every trial.
    pub trials: Vec<Trial>,
    /// The chosen α as blob stages.
    #[serde(skip)]
    pub lag: CommandLag,
}

/// The characterisation of [`select`] at `time_gap_s` only: `base` with
/// every time-gap list set to it.
fn at_time_gap(base: &CharacterizeConfig, time_gap_s: f64) -> CharacterizeConfig {
    let mut c = base.clone();
    c.steady.time_gaps_s = vec![time_gap_s];
    c.approach.time_gaps_s = vec![time_gap_s];
    c.overspeed.time_gaps_s = vec![time_gap_s];
    c.string.time_gaps_s = vec![time_gap_s];
    c.requirements.time_gaps_s = vec![time_gap_s];
    c
}

/// Select the lag of `policy` (a float policy; a lag it already has is
/// set aside) over `time_gaps_s` with the α of `alphas`, each trial a
/// `characterize` under `base` at one T (see the module doc).
pub fn select(
    policy: &PolicyFile,
    time_gaps_s: &[f64],
    alphas: &[f64],
    base: &CharacterizeConfig,
) -> Result<Selection> {
    ensure!(!time_gaps_s.is_empty(), "no time gap to select a lag for");
    let mut alphas = alphas.to_vec();
    alphas.sort_by(f64::total_cmp);
    alphas.dedup();
    ensure!(
        alphas.iter().all(|a| *a > 0.0 && *a <= 1.0),
        "--alphas: every α must be in (0, 1], got {alphas:?}"
    );
    ensure!(
        alphas.last() == Some(&1.0),
        "--alphas: the grid must end at 1 (no lag), got {alphas:?}"
    );
    base.validate()?;
    let pairs: Vec<(f64, f64)> = time_gaps_s
        .iter()
        .flat_map(|&t| alphas.iter().map(move |&a| (t, a)))
        .collect();
    let trials: Vec<Trial> = pairs
        .par_iter()
        .map(|&(t, alpha)| -> Result<Trial> {
            let candidate = policy.with_command_lag(uniform(alpha)?, PathBuf::from("(trial)"))?;
            let cfg = at_time_gap(base, t);
            let factory = model_factory(&candidate, Some(cfg.radar));
            let c = characterize(&factory, &cfg)
                .with_context(|| format!("characterising T = {t} s, α = {alpha}"))?;
            let failed: Vec<String> = c
                .checks
                .all()
                .iter()
                .filter(|k| !k.holds)
                .map(|k| format!("{}: {}", k.what, k.measured))
                .collect();
            Ok(Trial {
                time_gap_s: t,
                alpha,
                meets_every_line: failed.is_empty(),
                failed,
            })
        })
        .collect::<Result<_>>()?;
    let mut choices = Vec::new();
    for &t in time_gaps_s {
        let at_t: Vec<&Trial> = trials.iter().filter(|r| r.time_gap_s == t).collect();
        // From α = 1 down, as long as every trial meets every line.
        let passing_tail = at_t.iter().rev().take_while(|r| r.meets_every_line).last();
        choices.push(match passing_tail {
            Some(r) => Choice {
                time_gap_s: t,
                alpha: r.alpha,
                meets_every_line: true,
            },
            None => Choice {
                time_gap_s: t,
                alpha: 1.0,
                meets_every_line: false,
            },
        });
    }
    let lag = stages_of(&choices)?;
    Ok(Selection {
        choices,
        trials,
        lag,
    })
}

/// A lag of α `alpha` at every time gap (one stage to the wire's largest T).
fn uniform(alpha: f64) -> Result<CommandLag> {
    let alpha_milli = alpha_milli_of(alpha)
        .with_context(|| format!("--alphas: {alpha} is not a multiple of 0.001 in (0, 1]"))?;
    CommandLag::from_stages(&[LagStage {
        up_to_time_gap_ds: u8::MAX,
        alpha_milli,
    }])
    .map_err(|e| anyhow::anyhow!("{e}"))
}

/// The stages of `choices` (ascending in T): one per run of equal α, up to
/// the run's last T.
///
/// ```
/// use headway_report::commands::command_lag::{stages_of, Choice};
/// let c = |t, alpha| Choice { time_gap_s: t, alpha, meets_every_line: true };
/// let lag = stages_of(&[c(1.0, 0.3), c(1.1, 0.3), c(1.2, 0.2)]).unwrap();
/// assert_eq!(lag.stages.len(), 2);
/// assert_eq!((lag.stages[0].up_to_time_gap_ds, lag.stages[0].alpha_milli), (11, 300));
/// assert_eq!((lag.stages[1].up_to_time_gap_ds, lag.stages[1].alpha_milli), (12, 200));
/// ```
pub fn stages_of(choices: &[Choice]) -> Result<CommandLag> {
    let mut stages: Vec<LagStage> = Vec::new();
    for c in choices {
        let up_to = u8::try_from(time_gap_ds(c.time_gap_s))
            .with_context(|| format!("time gap {} s beyond the wire", c.time_gap_s))?;
        let alpha_milli = alpha_milli_of(c.alpha)
            .with_context(|| format!("α {} is not a multiple of 0.001", c.alpha))?;
        match stages.last_mut() {
            Some(last) if last.alpha_milli == alpha_milli => last.up_to_time_gap_ds = up_to,
            _ => stages.push(LagStage {
                up_to_time_gap_ds: up_to,
                alpha_milli,
            }),
        }
    }
    CommandLag::from_stages(&stages).map_err(|e| anyhow::anyhow!("{e}"))
}

/// The raw `TimeGap` steps (0.1 s) inside `[lo, hi]` s, as the controller
/// converts them ([`InputRange::wire_time_gap_limits_ds`]); `None` when no
/// step is inside.
///
/// ```
/// use headway_report::commands::command_lag::wire_time_gap_range;
/// assert_eq!(wire_time_gap_range(1.04, 1.96), Some((11, 19)));
/// ```
pub fn wire_time_gap_range(lo: f64, hi: f64) -> Option<(u32, u32)> {
    InputRange {
        min: lo as f32,
        max: hi as f32,
    }
    .wire_time_gap_limits_ds()
}

/// The time gaps of [`wire_time_gap_range`], s (empty when there is none).
///
/// ```
/// let t = headway_report::commands::command_lag::wire_time_gaps(1.0, 2.0);
/// assert_eq!((t.len(), t[0], t[10]), (11, 1.0, 2.0));
/// ```
pub fn wire_time_gaps(lo: f64, hi: f64) -> Vec<f64> {
    wire_time_gap_range(lo, hi)
        .map(|(a, b)| (a..=b).map(|d| f64::from(d) / 10.0).collect())
        .unwrap_or_default()
}

/// `command_lag.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CommandLagReport {
    /// Provenance.
    pub run: RunInfo,
    /// The policy.
    pub policy: headway_sim::models::PolicyInfo,
    /// The grid of α.
    pub alphas: Vec<f64>,
    /// The characterisation each trial ran (at one T).
    pub characterize: CharacterizeConfig,
    /// The result.
    pub selection: Selection,
    /// The chosen stages.
    pub stages: serde_json::Value,
}

/// [`select`] under `base` over the time gaps `policy` was validated for,
/// on the wire's 0.1 s steps; also returns those time gaps and where their
/// range comes from.
///
/// ```
/// use headway_report::commands::{command_lag::select_over_validated, models::IdmSet, policy_file::load};
/// let idm = load("idm", IdmSet::Spec).unwrap();
/// let e = select_over_validated(&idm, &[1.0], &Default::default()).unwrap_err();
/// assert!(e.to_string().contains("validated time-gap range"), "{e}");
/// ```
pub fn select_over_validated(
    policy: &PolicyFile,
    alphas: &[f64],
    base: &CharacterizeConfig,
) -> Result<(Selection, Vec<f64>, String)> {
    let Some((lo, hi, from)) = policy.validated_time_gaps()? else {
        bail!("--policy: no validated time-gap range to select a lag over (a td3.toml or actor.json with env.time_gaps_s)");
    };
    let time_gaps = wire_time_gaps(lo, hi);
    let selection = select(policy, &time_gaps, alphas, base)?;
    Ok((selection, time_gaps, from))
}

/// Select the lag of `policy` ([`select_over_validated`], the full
/// characterisation), and write `command_lag.toml`, `command_lag.json` and
/// `summary.txt` into `out`.
pub fn command_lag_to(policy: &PolicyFile, alphas: &[f64], out: &Path) -> Result<CommandLagReport> {
    let base = CharacterizeConfig::default();
    let (selection, time_gaps, from) = select_over_validated(policy, alphas, &base)?;
    let info = policy.info();
    let config =
        serde_json::json!({ "alphas": alphas, "time_gaps_s": time_gaps, "time_gaps_from": from });
    let report = CommandLagReport {
        run: RunInfo::new("command-lag", None, config),
        policy: info,
        alphas: alphas.to_vec(),
        characterize: base,
        stages: describe(&selection.lag),
        selection,
    };
    let dir = OutDir::create(out)?;
    let header = format!(
        "Command lag of docs/science.md §9.11: α per range of the desired time gap T.\n\
         Selected by `headway command-lag` for {} (the smallest α from which every\n\
         larger α of the grid meets every line of `characterize` at that T).",
        report.policy.path.as_deref().unwrap_or("the policy")
    );
    dir.write_bytes(
        FILE_NAME,
        to_toml(&report.selection.lag, &header).as_bytes(),
    )?;
    dir.write_json("command_lag.json", &report)?;
    dir.write_bytes("summary.txt", summary_text(&report).as_bytes())?;
    Ok(report)
}

/// The human summary of `report`.
pub fn summary_text(report: &CommandLagReport) -> String {
    let mut s = format!(
        "command lag for {}: α per T (smallest α from which every larger α of the grid meets every line)\n",
        report.policy.path.as_deref().unwrap_or("the policy")
    );
    for c in &report.selection.choices {
        let passing: Vec<String> = report
            .selection
            .trials
            .iter()
            .filter(|r| r.time_gap_s == c.time_gap_s && r.meets_every_line)
            .map(|r| format!("{}", r.alpha))
            .collect();
        s.push_str(&format!(
            "  T {:.1} s: α {}{}  (α meeting every line: {})\n",
            c.time_gap_s,
            c.alpha,
            if c.meets_every_line {
                ""
            } else {
                " — no α of the grid meets every line"
            },
            passing.join(" ")
        ));
    }
    s.push_str("stages:\n");
    for st in &report.selection.lag.stages {
        s.push_str(&format!(
            "  T up to {:.1} s: α {}\n",
            st.up_to_time_gap_s(),
            st.alpha()
        ));
    }
    s
}
