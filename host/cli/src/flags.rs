//! Flags several subcommands share, and the parsers of flag values (each
//! error names what was wrong; clap adds the flag).

use std::path::PathBuf;

use headway_report::commands::models::{IdmSet, ModelChoice, ModelKind};
use headway_report::commands::policy_file::{self, PolicyFile};

/// The `--data DIR` flag of the commands that read NGSIM data.
#[derive(Debug, Clone, clap::Args)]
pub struct DataArg {
    /// Folder holding `ngsim-i80/` (default: $HEADWAY_DATA, else the data/ shipped with headway).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
}

impl DataArg {
    /// Resolve the data folder (see [`headway_io::data_dir::resolve`]).
    pub fn resolve(&self) -> anyhow::Result<PathBuf> {
        headway_io::data_dir::resolve(self.data.as_deref())
    }

    /// `file` if given, else the 403 test events in the data folder.
    pub fn events_or_test_events(&self, file: Option<&PathBuf>) -> anyhow::Result<PathBuf> {
        match file {
            Some(p) => Ok(p.clone()),
            None => Ok(headway_io::data_dir::test_events(&self.resolve()?)),
        }
    }
}

/// The model flags shared by `simulate`, `fd` and `fuel`.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// Car-following model of the followers.
    #[arg(long, value_enum, default_value = "idm")]
    pub model: ModelKind,
    /// Desired time gap T of every follower, s (> 0).
    #[arg(long = "time-gap", value_name = "S", default_value_t = 1.5, value_parser = parse_time_gap, allow_negative_numbers = true)]
    pub time_gap: f64,
    /// IDM parameter set: `spec` (a = 1.0, b = 1.5) or `treiber2000` (a = 0.73, b = 1.67).
    #[arg(long = "idm-set", value_enum, default_value = "spec")]
    pub idm_set: IdmSet,
}

impl ModelArgs {
    /// The model the flags name.
    pub fn choice(&self) -> ModelChoice {
        ModelChoice {
            kind: self.model,
            time_gap_s: self.time_gap,
            idm_set: self.idm_set,
        }
    }
}

/// The `--policy` flags of the commands that run a policy (`eval`,
/// `characterize`).
///
/// ```
/// let a: headway_cli::flags::PolicyArgs = headway_cli::flags::parse_flags(&["--policy", "idm"]).unwrap();
/// assert_eq!(a.load().unwrap().kind(), "idm");
/// ```
#[derive(Debug, Clone, clap::Args)]
pub struct PolicyArgs {
    /// `idm`, `cth`, `cth:K_S,K_V`, `cth:K_S,K_V,ALPHA` or `cth:k_s=..,k_v=..,alpha=..,closing_k_v=..,tau=..,delta=..` (the reference law), an actor.json (float policy), a .hwp blob (firmware controller) or an .onnx actor.
    #[arg(long, value_name = "PATH")]
    pub policy: String,
    /// IDM parameter set of `--policy idm` (and of characterize's IDM baseline).
    #[arg(long = "idm-set", value_enum, default_value = "spec")]
    pub idm_set: IdmSet,
}

impl PolicyArgs {
    /// Load the policy the flags name (errors name the file).
    pub fn load(&self) -> anyhow::Result<PolicyFile> {
        policy_file::load(&self.policy, self.idm_set)
    }
}

/// Parse `--time-gap`: a finite positive number of seconds, at most 10.
///
/// ```
/// assert_eq!(headway_cli::flags::parse_time_gap("1.5"), Ok(1.5));
/// assert!(headway_cli::flags::parse_time_gap("0").is_err());
/// ```
pub fn parse_time_gap(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number of seconds"))?;
    if v.is_finite() && v > 0.0 && v <= 10.0 {
        Ok(v)
    } else {
        Err(format!("time gap must be within (0, 10] s, got {s}"))
    }
}

/// Parse `--followers`: a whole number of vehicles in 1..=100000.
///
/// ```
/// assert_eq!(headway_cli::flags::parse_followers("30"), Ok(30));
/// assert!(headway_cli::flags::parse_followers("0").is_err());
/// ```
pub fn parse_followers(s: &str) -> Result<usize, String> {
    let n: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a whole number of vehicles"))?;
    if (1..=100_000).contains(&n) {
        Ok(n)
    } else {
        Err(format!("followers must be within 1..=100000, got {n}"))
    }
}

/// A parsed `--mix`: `(time gap s, percent)` shares.
#[derive(Debug, Clone, PartialEq)]
pub struct Mix(pub Vec<(f64, f64)>);

/// Parse `--mix` (`T:percent,...`, percentages adding up to 100).
///
/// ```
/// use headway_cli::flags::{parse_mix, Mix};
/// assert_eq!(parse_mix("1.0:60,2.0:40"), Ok(Mix(vec![(1.0, 60.0), (2.0, 40.0)])));
/// assert!(parse_mix("1.0:60,2.0:30").is_err());
/// ```
pub fn parse_mix(s: &str) -> Result<Mix, String> {
    let mut shares = Vec::new();
    for part in s.split(',') {
        let (t, p) = part
            .split_once(':')
            .ok_or_else(|| format!("`{part}` is not `T:percent`"))?;
        let t = parse_time_gap(t)?;
        let p: f64 = p
            .trim()
            .parse()
            .map_err(|_| format!("`{p}` in `{part}` is not a percentage"))?;
        if !(p.is_finite() && (0.0..=100.0).contains(&p)) {
            return Err(format!("percentage {p} in `{part}` is outside 0..=100"));
        }
        shares.push((t, p));
    }
    let total: f64 = shares.iter().map(|(_, p)| p).sum();
    if (total - 100.0).abs() > 1e-6 {
        return Err(format!("percentages add up to {total}, not 100"));
    }
    Ok(Mix(shares))
}

/// Parse a fraction in [0, 1).
///
/// ```
/// assert_eq!(headway_cli::flags::parse_fraction("0.2"), Ok(0.2));
/// assert!(headway_cli::flags::parse_fraction("1").is_err());
/// ```
pub fn parse_fraction(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if !(0.0..1.0).contains(&v) {
        return Err(format!("{v} is not in [0, 1)"));
    }
    Ok(v)
}

/// Shortest `fd --duration`, s: the OU leader (`docs/science.md` §4) holds
/// 19 speed levels and 2 stops for U[20, 60] s each (840 s on average) and
/// must fit them into the run. Measured with `headway fd --model idm
/// --duration D --seed S`: at 720 s every seed of 1-30 draws a leader, at
/// 700 s seed 8 does not, at 650 s seed 1 does not, at 640 s none of 2-6.
///
/// ```
/// assert_eq!(headway_cli::flags::MIN_FD_DURATION_S, 720.0);
/// ```
pub const MIN_FD_DURATION_S: f64 = 720.0;

/// Parse a duration in seconds within [`MIN_FD_DURATION_S`]..=86400.
///
/// ```
/// assert_eq!(headway_cli::flags::parse_duration("900"), Ok(900.0));
/// assert!(headway_cli::flags::parse_duration("-5").is_err());
/// let e = headway_cli::flags::parse_duration("600").unwrap_err();
/// assert!(e.contains("720..=86400") && e.contains("OU leader"), "{e}");
/// ```
pub fn parse_duration(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number of seconds"))?;
    if v.is_finite() && (MIN_FD_DURATION_S..=86_400.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "duration must be within {MIN_FD_DURATION_S}..=86400 s, got {s} (the OU leader's 19 levels and 2 stops, \
             held 20-60 s each, need about that long)"
        ))
    }
}

/// Parse one subcommand's flags alone (for tests): `extra` are the
/// arguments after the program name.
///
/// ```
/// let a: headway_cli::flags::DataArg = headway_cli::flags::parse_flags(&["--data", "/d"]).unwrap();
/// assert_eq!(a.data, Some("/d".into()));
/// ```
pub fn parse_flags<A: clap::Args + clap::FromArgMatches>(extra: &[&str]) -> Result<A, clap::Error> {
    let cmd = A::augment_args(clap::Command::new("t"));
    let m = cmd.try_get_matches_from(std::iter::once("t").chain(extra.iter().copied()))?;
    A::from_arg_matches(&m)
}

/// The message [`parse_flags`] gives for `extra`, for the tests that check
/// each bad flag is named; panics when `extra` parses.
///
/// ```
/// let e = headway_cli::flags::flag_error::<headway_cli::flags::ModelArgs>(&["--time-gap", "-1"]);
/// assert!(e.contains("--time-gap"), "{e}");
/// ```
pub fn flag_error<A>(extra: &[&str]) -> String
where
    A: clap::Args + clap::FromArgMatches + std::fmt::Debug,
{
    parse_flags::<A>(extra)
        .expect_err("the flags should be refused")
        .to_string()
}

/// `--plan DIR --shard I/N` of a sweep's `run` step (`sweep`, `seeds`).
///
/// ```
/// let a: headway_cli::flags::ShardRunArgs = headway_cli::flags::parse_flags(&["--plan", "p", "--shard", "1/2"]).unwrap();
/// assert_eq!((a.shard.index, a.shard.count), (1, 2));
/// ```
#[derive(Debug, Clone, clap::Args)]
pub struct ShardRunArgs {
    /// Folder written by the `plan` step.
    #[arg(long, value_name = "DIR")]
    pub plan: std::path::PathBuf,
    /// `I/N`: run the jobs with index % N == I (0 <= I < N).
    #[arg(long, value_name = "I/N", value_parser = headway_report::commands::reproduce::parse_shard, default_value = "0/1")]
    pub shard: headway_report::commands::reproduce::Shard,
}
