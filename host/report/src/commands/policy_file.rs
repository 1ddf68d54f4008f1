//! `--policy PATH`: one loader for every kind of policy the commands run.
//!
//! | `PATH` | model |
//! |---|---|
//! | `idm` | the IDM of docs/science.md §5 (`--idm-set` picks the parameters) |
//! | `cth`, `cth:K_S,K_V` | the constant-time-gap reference law of docs/science.md §2c ([`Cth`]; default gains, or these two), behind the radar as the policies are |
//! | `*.json` | an `actor.json` of `headway train`: the float policy ([`PolicyModel`]), followed by the command lag of a `command_lag.toml` beside it ([`super::command_lag`]) |
//! | `*.hwp` | a policy blob: the firmware controller, fixed point, envelope on ([`FirmwareModel`]) |
//! | `*.onnx` | an ONNX actor read by `policy_export` (any actor of the supported shape): the float policy, with the lag beside it as for `*.json` |

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context, Result};

use super::command_lag;
use super::models::IdmSet;
use crate::actor_onnx::ActorOnnx;
use headway_firmware::policy::CommandLag;
use headway_rl::model::PolicyModel;
use headway_rl::td3::Policy;
use headway_sim::models::command_lag::CommandLagged;
use headway_sim::models::cth::{Cth, CthParams};
use headway_sim::models::firmware::{FirmwareConfig, FirmwareModel};
use headway_sim::models::idm::Idm;
use headway_sim::models::{CarFollowingModel, PolicyInfo};

/// A policy blob held at a 4-byte aligned address (the firmware loader
/// reads blobs in place and needs that alignment); policy_export's type.
pub use headway_policy_export::quant::AlignedBlob;

/// A loaded `--policy`.
#[derive(Debug, Clone)]
pub enum PolicyFile {
    /// The human-driver model.
    Idm(IdmSet),
    /// The constant-time-gap reference law.
    Reference(CthParams),
    /// A float policy from an `actor.json`.
    Float {
        /// Where it was read from.
        path: PathBuf,
        /// The policy.
        policy: Arc<Policy>,
        /// The command lag after it and the file it was read from (`None`:
        /// the network's command as it is).
        command_lag: Option<(CommandLag, PathBuf)>,
    },
    /// A `.hwp` blob run by the firmware controller.
    Firmware {
        /// Where it was read from.
        path: PathBuf,
        /// The blob.
        blob: Arc<AlignedBlob>,
        /// The replay settings.
        config: FirmwareConfig,
    },
}

/// `actor.json` as `headway train` writes it (only the policy is needed).
#[derive(serde::Deserialize)]
struct ActorFile {
    policy: Policy,
}

/// The training config recorded in an `actor.json` written by `headway
/// train` (`run.config`); `None` for a bare policy file. Errors name the file.
pub fn training_config(path: &Path) -> Result<Option<headway_rl::td3::Td3Config>> {
    #[derive(serde::Deserialize)]
    struct Run {
        config: serde_json::Value,
    }
    #[derive(serde::Deserialize)]
    struct WithRun {
        run: Option<Run>,
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let Ok(WithRun { run: Some(run) }) = serde_json::from_str::<WithRun>(&text) else {
        return Ok(None);
    };
    let cfg = serde_json::from_value(run.config)
        .with_context(|| format!("{}: run.config is not a training config", path.display()))?;
    Ok(Some(cfg))
}

/// Load `spec`: `idm`, `cth[:...]` (the reference law in the forms [`reference_spec`] names), or a path ending in `.json`, `.hwp` or `.onnx`.
/// `idm_set` applies to `idm`. Errors name the file and what is wrong.
///
/// ```
/// use headway_report::commands::{policy_file::{load, PolicyFile}, models::IdmSet};
/// assert!(matches!(load("idm", IdmSet::Spec).unwrap(), PolicyFile::Idm(IdmSet::Spec)));
/// let e = load("missing.onnx", IdmSet::Spec).unwrap_err();
/// assert!(format!("{e:#}").contains("missing.onnx"));
/// assert!(format!("{:#}", load("policy.txt", IdmSet::Spec).unwrap_err()).contains("policy.txt"));
/// ```
pub fn load(spec: &str, idm_set: IdmSet) -> Result<PolicyFile> {
    if spec == "idm" {
        return Ok(PolicyFile::Idm(idm_set));
    }
    if spec == "cth" || spec.starts_with("cth:") {
        return reference_law(spec, &spec[3..]);
    }
    let path = Path::new(spec);
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("json") => load_actor(path),
        Some("hwp") => load_blob(path),
        Some("onnx") => load_onnx(path),
        _ => bail!(
            "--policy {}: expected `idm`, `cth`, an actor.json, a .hwp blob or an .onnx actor",
            path.display()
        ),
    }
}

/// The names of the reference law's values in `cth:NAME=VALUE,...`, with
/// their fields of [`CthParams`].
const REFERENCE_KEYS: [&str; 6] = ["k_s", "k_v", "alpha", "closing_k_v", "tau", "delta"];

/// `cth` (the reference law's defaults), `cth:K_S,K_V` (its gap gain
/// and relative-speed gain, everything else default), `cth:K_S,K_V,ALPHA`
/// (and its command lag α), or `cth:NAME=VALUE,...` with the names
/// `k_s`, `k_v`, `alpha`, `closing_k_v` (the closing gain), `tau` and
/// `delta` (the leader prefilter) of `docs/science.md` §2c and §9.10
/// ([`reference_spec`] writes it); `rest` is what follows `cth` in `spec`.
///
/// ```
/// use headway_report::commands::{policy_file::{load, PolicyFile}, models::IdmSet};
/// let PolicyFile::Reference(p) = load("cth:0.1,1.0", IdmSet::Spec).unwrap() else { panic!() };
/// assert_eq!((p.gap_gain_per_s2, p.rel_speed_gain), (0.1, 1.0));
/// let e = format!("{:#}", load("cth:0.1", IdmSet::Spec).unwrap_err());
/// assert!(e.contains("--policy cth:0.1") && e.contains("K_S,K_V"), "{e}");
/// let PolicyFile::Reference(p) = load("cth:0.1,1.0,0.3", IdmSet::Spec).unwrap() else { panic!() };
/// assert_eq!(p.smoothing, 0.3);
/// let e = format!("{:#}", load("cth:0.1,1.0,0", IdmSet::Spec).unwrap_err());
/// assert!(e.contains("smoothing"), "{e}");
/// let PolicyFile::Reference(p) = load("cth:k_v=0.9,closing_k_v=1.2,tau=1,delta=0.3", IdmSet::Spec).unwrap() else { panic!() };
/// assert_eq!((p.rel_speed_gain, p.closing_rel_speed_gain, p.leader_deadband_mps), (0.9, Some(1.2), 0.3));
/// let e = format!("{:#}", load("cth:k_v=0.9,gain=2", IdmSet::Spec).unwrap_err());
/// assert!(e.contains("`gain`") && e.contains("closing_k_v"), "{e}");
/// ```
fn reference_law(spec: &str, rest: &str) -> Result<PolicyFile> {
    let mut p = CthParams::default();
    if rest.contains('=') {
        for pair in rest.trim_start_matches(':').split(',') {
            let (key, value) = pair.split_once('=').unwrap_or((pair, ""));
            let (key, value) = (key.trim(), value.trim());
            let Ok(v) = value.parse::<f64>() else {
                bail!("--policy {spec}: `{key}` needs a number, got `{value}`");
            };
            match key {
                "k_s" => p.gap_gain_per_s2 = v,
                "k_v" => p.rel_speed_gain = v,
                "alpha" => p.smoothing = v,
                "closing_k_v" => p.closing_rel_speed_gain = Some(v),
                "tau" => p.leader_filter_s = v,
                "delta" => p.leader_deadband_mps = v,
                _ => bail!(
                    "--policy {spec}: unknown name `{key}` (expected one of {})",
                    REFERENCE_KEYS.join(", ")
                ),
            }
        }
    } else if !rest.is_empty() {
        let gains: Vec<Option<f64>> = rest
            .strip_prefix(':')
            .unwrap_or("?")
            .split(',')
            .map(|t| t.trim().parse().ok())
            .collect();
        match gains[..] {
            [Some(k_s), Some(k_v)] => (p.gap_gain_per_s2, p.rel_speed_gain) = (k_s, k_v),
            [Some(k_s), Some(k_v), Some(alpha)] => {
                (p.gap_gain_per_s2, p.rel_speed_gain, p.smoothing) = (k_s, k_v, alpha)
            }
            _ => bail!(
                "--policy {spec}: expected `cth`, `cth:K_S,K_V`, `cth:K_S,K_V,ALPHA` or `cth:NAME=VALUE,...` (numbers, e.g. cth:0.1,1.0)"
            ),
        }
    }
    p.validate().with_context(|| format!("--policy {spec}"))?;
    Ok(PolicyFile::Reference(p))
}

/// The `--policy` spec of the reference law `p` (`cth:NAME=VALUE,...`, the
/// values in full: it loads back to `p` exactly where `p` keeps the
/// defaults of the values the spec has no name for, S0, v_set, k_C and the
/// clamps).
///
/// ```
/// use headway_report::commands::{policy_file::{load, reference_spec, PolicyFile}, models::IdmSet};
/// use headway_sim::models::cth::CthParams;
/// let p = CthParams { gap_gain_per_s2: 0.1 / 3.0, closing_rel_speed_gain: Some(1.2), ..Default::default() };
/// let spec = reference_spec(&p);
/// assert!(spec.starts_with("cth:k_s=0.0333"), "{spec}");
/// let PolicyFile::Reference(q) = load(&spec, IdmSet::Spec).unwrap() else { panic!() };
/// assert_eq!(q, p);
/// ```
pub fn reference_spec(p: &CthParams) -> String {
    let mut spec = format!(
        "cth:k_s={},k_v={},alpha={}",
        p.gap_gain_per_s2, p.rel_speed_gain, p.smoothing
    );
    if let Some(k) = p.closing_rel_speed_gain {
        spec.push_str(&format!(",closing_k_v={k}"));
    }
    if p.leader_filter_s != 0.0 || p.leader_deadband_mps != 0.0 {
        spec.push_str(&format!(
            ",tau={},delta={}",
            p.leader_filter_s, p.leader_deadband_mps
        ));
    }
    spec
}

/// Read an `actor.json` (the file of `headway train`, or a bare [`Policy`]),
/// with the command lag beside it.
pub fn load_actor(path: &Path) -> Result<PolicyFile> {
    let policy = read_actor(path)?;
    with_lag_beside(float_policy(path, policy)?)
}

/// The network of an `actor.json`.
fn read_actor(path: &Path) -> Result<Policy> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let policy = match serde_json::from_str::<ActorFile>(&text) {
        Ok(a) => a.policy,
        Err(e) => serde_json::from_str::<Policy>(&text).map_err(|_| {
            anyhow::anyhow!(
                "{}: not an actor.json (line {}, column {}): {e}",
                path.display(),
                e.line(),
                e.column()
            )
        })?,
    };
    Ok(policy)
}

/// Read an ONNX actor (see `headway_policy_export::onnx::read` for the graphs it
/// accepts) as the float policy.
pub fn load_onnx(path: &Path) -> Result<PolicyFile> {
    let policy = Policy::load_onnx(path)?;
    with_lag_beside(float_policy(path, policy)?)
}

/// The float network of the `actor.json` or `.onnx` at `spec` alone: a
/// `command_lag.toml` beside it is not read (`headway command-lag`
/// selects a new one, also where the old one no longer fits).
///
/// ```
/// use headway_report::commands::policy_file::load_network;
/// let e = load_network("idm").unwrap_err().to_string();
/// assert!(e.contains("actor.json or an .onnx"), "{e}");
/// ```
pub fn load_network(spec: &str) -> Result<PolicyFile> {
    let path = Path::new(spec);
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    let policy = match ext.as_deref() {
        Some("json") => read_actor(path)?,
        Some("onnx") => Policy::load_onnx(path)?,
        _ => bail!("--policy {spec}: expected an actor.json or an .onnx actor"),
    };
    float_policy(path, policy)
}

/// The float policy read from `path`, once it passes its checks.
fn float_policy(path: &Path, policy: Policy) -> Result<PolicyFile> {
    policy
        .validate()
        .with_context(|| format!("{}: invalid policy", path.display()))?;
    Ok(PolicyFile::Float {
        path: path.to_path_buf(),
        policy: Arc::new(policy),
        command_lag: None,
    })
}

/// `file` followed by the command lag of the `command_lag.toml` beside it,
/// if there is one; the lag must cover the policy's validated time gaps,
/// as a blob's must.
fn with_lag_beside(file: PolicyFile) -> Result<PolicyFile> {
    let PolicyFile::Float { path, .. } = &file else {
        return Ok(file);
    };
    let Some(beside) = command_lag::beside(path) else {
        return Ok(file);
    };
    let lag = command_lag::read(&beside)?;
    if let Some((lo, hi, from)) = file.validated_time_gaps()? {
        let range = command_lag::wire_time_gap_range(lo, hi);
        lag.validate(range)
            .map_err(|e| anyhow::anyhow!("{}: {e} (the time gaps of {from})", beside.display()))?;
    }
    file.with_command_lag(lag, beside)
}

/// Read a `.hwp` blob and check it loads in the firmware.
pub fn load_blob(path: &Path) -> Result<PolicyFile> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let blob = AlignedBlob::new(&bytes);
    let config = FirmwareConfig::default();
    FirmwareModel::new(blob.bytes(), config).with_context(|| format!("{}", path.display()))?;
    Ok(PolicyFile::Firmware {
        path: path.to_path_buf(),
        blob: Arc::new(blob),
        config,
    })
}

impl PolicyFile {
    /// A fresh model (one per run; runs in parallel each build their own).
    pub fn model(&self) -> Result<Box<dyn CarFollowingModel + '_>> {
        Ok(match self {
            PolicyFile::Idm(set) => Box::new(Idm::new(set.params()).context("IDM parameters")?),
            PolicyFile::Reference(p) => Box::new(Cth::new(*p).context("reference law parameters")?),
            PolicyFile::Float {
                policy,
                command_lag: None,
                ..
            } => Box::new(PolicyModel::new(policy.clone())),
            PolicyFile::Float {
                policy,
                command_lag: Some((lag, _)),
                ..
            } => Box::new(CommandLagged::new(
                PolicyModel::new(policy.clone()),
                lag.clone(),
            )),
            PolicyFile::Firmware { blob, config, .. } => {
                Box::new(FirmwareModel::new(blob.bytes(), *config)?)
            }
        })
    }

    /// This float policy followed by `lag` (read from `from`) instead of
    /// any lag it had; an error for any other kind of policy.
    ///
    /// ```
    /// use headway_report::commands::{policy_file::load, models::IdmSet};
    /// let e = load("idm", IdmSet::Spec).unwrap().with_command_lag(Default::default(), "x".into());
    /// assert!(e.unwrap_err().to_string().contains("float policy"));
    /// ```
    pub fn with_command_lag(&self, lag: CommandLag, from: PathBuf) -> Result<PolicyFile> {
        let PolicyFile::Float { path, policy, .. } = self else {
            bail!(
                "--policy: a command lag follows a float policy (an actor.json or .onnx), not {}",
                self.kind()
            );
        };
        Ok(PolicyFile::Float {
            path: path.clone(),
            policy: policy.clone(),
            command_lag: Some((lag, from)),
        })
    }

    /// The time gaps T the policy was trained and validated for, s, and
    /// where that range comes from: a blob's validated domain, or the
    /// training config of a float policy (the `run.config` of an
    /// actor.json; for an ONNX actor the `td3.toml` or `actor.json` beside
    /// it). `None`: no range is known (IDM, the reference law, a bare
    /// policy file).
    ///
    /// ```
    /// use headway_report::commands::{policy_file::load, models::IdmSet};
    /// assert_eq!(load("idm", IdmSet::Spec).unwrap().validated_time_gaps().unwrap(), None);
    /// ```
    pub fn validated_time_gaps(&self) -> Result<Option<(f64, f64, String)>> {
        let range = |gaps: &[f64], from: String| {
            let lo = gaps.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = gaps.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (lo.is_finite() && hi.is_finite()).then_some((lo, hi, from))
        };
        Ok(match self {
            PolicyFile::Idm(_) | PolicyFile::Reference(_) => None,
            PolicyFile::Firmware { path, blob, .. } => {
                let p = headway_firmware::policy::Policy::load(blob.bytes())
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                let t = p.header().domain.time_gap_s;
                Some((
                    f64::from(t.min),
                    f64::from(t.max),
                    format!("the validated domain of {}", path.display()),
                ))
            }
            PolicyFile::Float { path, .. } => {
                let beside_toml = path.with_file_name("td3.toml");
                let beside_json = path.with_file_name("actor.json");
                if path.extension().is_some_and(|e| e == "json") {
                    training_config(path)?.and_then(|c| {
                        range(
                            &c.env.time_gaps_s,
                            format!("env.time_gaps_s of {}", path.display()),
                        )
                    })
                } else if beside_toml.is_file() {
                    let c = headway_rl::td3::Td3Config::load(&beside_toml)?;
                    range(
                        &c.env.time_gaps_s,
                        format!("env.time_gaps_s of {}", beside_toml.display()),
                    )
                } else if beside_json.is_file() {
                    training_config(&beside_json)?.and_then(|c| {
                        range(
                            &c.env.time_gaps_s,
                            format!("env.time_gaps_s of {}", beside_json.display()),
                        )
                    })
                } else {
                    None
                }
            }
        })
    }

    /// `Ok` when `time_gap_s` is within [`PolicyFile::validated_time_gaps`]
    /// (or no range is known); otherwise an error naming `--time-gap`, the
    /// range and where it comes from.
    ///
    /// ```
    /// use headway_report::commands::{policy_file::load, models::IdmSet};
    /// let p = load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../policies/td3-i80/policy.hwp"), IdmSet::Spec).unwrap();
    /// assert!(p.check_time_gap(1.5).is_ok());
    /// let e = p.check_time_gap(5.0).unwrap_err().to_string();
    /// assert!(e.contains("--time-gap 5") && e.contains("[1, 2] s"), "{e}");
    /// ```
    pub fn check_time_gap(&self, time_gap_s: f64) -> Result<()> {
        // The wire carries T in 0.1 s steps: compare with a margin far
        // below that step.
        const EPS: f64 = 1e-6;
        if let Some((lo, hi, from)) = self.validated_time_gaps()? {
            if !(time_gap_s >= lo - EPS && time_gap_s <= hi + EPS) {
                bail!(
                    "--time-gap {time_gap_s}: outside the time gaps [{lo}, {hi}] s the policy was \
                     trained and validated for ({from}); beyond them it extrapolates (the ECU \
                     clamps T into this range)"
                );
            }
        }
        Ok(())
    }

    /// Short name: `idm`, `cth`, `td3` or `firmware`.
    pub fn kind(&self) -> &'static str {
        match self {
            PolicyFile::Idm(_) => "idm",
            PolicyFile::Reference(_) => "cth",
            PolicyFile::Float { .. } => "td3",
            PolicyFile::Firmware { .. } => "firmware",
        }
    }

    /// Provenance for the JSON outputs.
    pub fn info(&self) -> PolicyInfo {
        match self {
            PolicyFile::Idm(set) => PolicyInfo {
                kind: "idm".into(),
                path: None,
                detail: serde_json::json!({ "idm_set": set, "idm": set.params() }),
            },
            PolicyFile::Reference(p) => PolicyInfo {
                kind: "cth".into(),
                path: None,
                detail: serde_json::json!({ "cth": p }),
            },
            PolicyFile::Float {
                path,
                policy,
                command_lag,
            } => {
                let mut info = policy.info(Some(path.display().to_string()));
                if let (Some((lag, from)), Some(detail)) =
                    (command_lag, info.detail.as_object_mut())
                {
                    detail.insert(
                        "command_lag".into(),
                        serde_json::json!({
                            "file": from.display().to_string(),
                            "stages": command_lag::describe(lag),
                        }),
                    );
                }
                info
            }
            PolicyFile::Firmware { path, blob, config } => {
                let id = FirmwareModel::new(blob.bytes(), *config)
                    .map(|m| m.policy_id())
                    .unwrap_or(0);
                PolicyInfo {
                    kind: "firmware".into(),
                    path: Some(path.display().to_string()),
                    detail: serde_json::json!({
                        "policy_id": format!("{id:08x}"),
                        "bytes": blob.bytes().len(),
                        "replay": config,
                    }),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use headway_rl::model::dev_blob;
    use headway_rl::td3::Td3Config;
    use headway_sim::models::BatchInputs;
    use rand::SeedableRng;

    fn policy() -> Policy {
        Policy::new(
            &Td3Config::default(),
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(5),
        )
        .unwrap()
    }

    #[test]
    fn loads_each_kind_and_names_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = policy();
        let actor = dir.path().join("actor.json");
        std::fs::write(
            &actor,
            serde_json::to_string(&serde_json::json!({ "run": {}, "policy": p })).unwrap(),
        )
        .unwrap();
        let hwp = dir.path().join("policy.hwp");
        std::fs::write(&hwp, dev_blob(&p).unwrap()).unwrap();

        let f = load(actor.to_str().unwrap(), IdmSet::Spec).unwrap();
        assert_eq!(f.kind(), "td3");
        let h = load(hwp.to_str().unwrap(), IdmSet::Spec).unwrap();
        assert_eq!(h.kind(), "firmware");
        assert_eq!(h.info().detail["bytes"], dev_blob(&p).unwrap().len());

        // Float and firmware give close commands on the same state once
        // the envelope's jerk limit has let the command ramp from 0.
        let input = BatchInputs {
            speed_mps: &[15.0, 8.0],
            // |Δv| < 1 m/s: the gap is held fixed (firmware GapStuck rule).
            rel_speed_mps: &[-0.5, 0.5],
            gap_m: &[30.0, 12.0],
            time_gap_s: &[1.5, 1.0],
        };
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        f.model().unwrap().accelerations(&input, &mut a);
        let mut fw = h.model().unwrap();
        fw.accelerations(&input, &mut b);
        assert!(
            b.iter().all(|x| x.abs() <= 0.5 + 1e-6),
            "jerk-limited first cycle: {b:?}"
        );
        for _ in 0..20 {
            fw.accelerations(&input, &mut b);
        }
        for j in 0..2 {
            assert!((a[j] - b[j]).abs() < 0.05, "{a:?} vs {b:?}");
        }

        let bad = dir.path().join("bad.hwp");
        std::fs::write(&bad, b"not a blob").unwrap();
        let e = format!(
            "{:#}",
            load(bad.to_str().unwrap(), IdmSet::Spec).unwrap_err()
        );
        assert!(e.contains("bad.hwp") && e.contains("refuses"), "{e}");
        let bad_json = dir.path().join("bad.json");
        std::fs::write(&bad_json, "{\n \"policy\": 3 }").unwrap();
        let e = format!(
            "{:#}",
            load(bad_json.to_str().unwrap(), IdmSet::Spec).unwrap_err()
        );
        assert!(e.contains("bad.json") && e.contains("line 2"), "{e}");
        let e = format!("{:#}", load("missing.json", IdmSet::Spec).unwrap_err());
        assert!(e.contains("missing.json"), "{e}");
    }

    #[test]
    fn a_command_lag_beside_the_actor_follows_the_float_policy() {
        let dir = tempfile::tempdir().unwrap();
        let actor = dir.path().join("actor.json");
        std::fs::write(
            &actor,
            serde_json::to_string(&serde_json::json!({ "policy": policy() })).unwrap(),
        )
        .unwrap();
        let bare = load(actor.to_str().unwrap(), IdmSet::Spec).unwrap();
        std::fs::write(
            dir.path().join(command_lag::FILE_NAME),
            "[[stage]]\nup_to_time_gap_s = 1.2\nalpha = 0.5\n\n[[stage]]\nup_to_time_gap_s = 2.0\nalpha = 0.25\n",
        )
        .unwrap();
        let lagged = load(actor.to_str().unwrap(), IdmSet::Spec).unwrap();
        let stages = &lagged.info().detail["command_lag"]["stages"];
        assert_eq!(stages[1]["alpha"], 0.25, "{stages}");
        assert!(bare.info().detail.get("command_lag").is_none());
        let input = BatchInputs {
            speed_mps: &[15.0, 15.0],
            rel_speed_mps: &[-2.0, -2.0],
            gap_m: &[20.0, 20.0],
            time_gap_s: &[1.0, 1.5],
        };
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        bare.model().unwrap().accelerations(&input, &mut a);
        let mut m = lagged.model().unwrap();
        m.accelerations(&input, &mut b);
        // From 0, α(T) of the way: 0.5 at T = 1.0 s, 0.25 at T = 1.5 s.
        assert!((b[0] - 0.5 * a[0]).abs() < 1e-12 && (b[1] - 0.25 * a[1]).abs() < 1e-12);
        m.accelerations(&input, &mut b);
        assert!(
            (b[1] - (0.25 * a[1] + 0.25 * 0.75 * a[1])).abs() < 1e-12,
            "{b:?}"
        );
        // A bad file is an error naming it and its line.
        std::fs::write(
            dir.path().join(command_lag::FILE_NAME),
            "[[stage]]\nup_to_time_gap_s = 2.0\nalpha = 0\n",
        )
        .unwrap();
        let e = format!(
            "{:#}",
            load(actor.to_str().unwrap(), IdmSet::Spec).unwrap_err()
        );
        assert!(e.contains("command_lag.toml line 3"), "{e}");
    }
}
