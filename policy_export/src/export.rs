//! [`export`]: the whole path, ONNX file → [`FloatActor`] (checked against
//! tract's own run of the file) → quantised blob → [`QuantReport`].

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use crate::actor::FloatActor;
use crate::attrib::{attribute, sensitivity};
use crate::calib::{Calibration, EventRow, GridConfig};
use crate::onnx;
use crate::quant::{calibration_maxima, open_loop, output_range, quantise, QuantConfig, Quantised};
use crate::reference::TractReference;
use crate::report::{LayerQuant, OpenLoop, QuantReport};
use headway_io::output::write_atomic;

/// Largest |FloatActor − tract| accepted on the calibration states, m/s²:
/// above it the ONNX reading and tract's disagree and the export stops.
///
/// ```
/// assert!(headway_policy_export::export::READING_TOLERANCE_MPS2 <= 1e-4);
/// ```
pub const READING_TOLERANCE_MPS2: f64 = 1e-4;

/// States per tract run.
const TRACT_BATCH: usize = 8192;

/// Everything configurable about an export. `Default`: the defaults of
/// [`QuantConfig`] and [`GridConfig`].
///
/// ```
/// let c = headway_policy_export::export::ExportConfig::default();
/// assert_eq!(c.quant.max_error_goal_mps2, 0.01);
/// ```
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ExportConfig {
    /// Quantisation settings.
    pub quant: QuantConfig,
    /// The calibration grid and time gaps.
    pub grid: GridConfig,
    /// The command lag the blob carries (none by default).
    #[serde(default)]
    pub command_lag: headway_firmware::policy::CommandLag,
}

/// The result of [`export`].
#[derive(Debug, Clone)]
pub struct Exported {
    /// The actor as read from the ONNX file.
    pub actor: FloatActor,
    /// The blob.
    pub quantised: Quantised,
    /// The report (`closed_loop` empty: the host fills it).
    pub report: QuantReport,
}

/// The tract commands for `states`, as `f64`.
fn tract_commands(tract: &TractReference, states: &[[f32; 4]]) -> Result<Vec<f64>> {
    let mut out = Vec::with_capacity(states.len());
    for chunk in states.chunks(TRACT_BATCH) {
        out.extend(tract.run(chunk)?.into_iter().map(f64::from));
    }
    Ok(out)
}

/// Exports the ONNX actor at `onnx_path`: reads it, runs tract on it over
/// the calibration states (`rows` at every time gap, plus the grid) and
/// checks the reading against tract, quantises, and measures the open-loop
/// error against tract. `run` is the provenance recorded in the report;
/// `ngsim_source` names where `rows` came from.
///
/// ```
/// use headway_policy_export::{calib::{Axis, GridConfig}, export::{export, ExportConfig}, onnx, FloatActor};
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("actor.onnx");
/// std::fs::write(&path, onnx::write(&FloatActor::zeros(4, &[8])).unwrap()).unwrap();
/// let mut cfg = ExportConfig::default();
/// cfg.grid.speed_mps = Axis { min: 0.0, max: 30.0, points: 3 };
/// let e = export(&path, &[], None, &cfg, serde_json::Value::Null).unwrap();
/// assert!(e.report.open_loop.goal_met);
/// ```
pub fn export(
    onnx_path: &Path,
    rows: &[EventRow],
    ngsim_source: Option<String>,
    cfg: &ExportConfig,
    run: serde_json::Value,
) -> Result<Exported> {
    let actor = onnx::read(onnx_path)?;
    if actor.n_inputs() != 4 {
        bail!(
            "{}: the actor has {} inputs; the controller's policy takes 4: (v, Δv, S, T) (docs/science.md §1)",
            onnx_path.display(),
            actor.n_inputs()
        );
    }
    let range = output_range(&actor).with_context(|| onnx_path.display().to_string())?;
    let tract = TractReference::load(onnx_path)?;
    let calib = Calibration::new(rows, &cfg.grid);
    let float_ngsim = tract_commands(&tract, &calib.ngsim)?;
    let float_grid = tract_commands(&tract, &calib.grid)?;
    let mut reading = 0.0f64;
    for (s, &t) in calib.all().zip(float_ngsim.iter().chain(&float_grid)) {
        reading = reading.max((f64::from(actor.act(s)) - t).abs());
    }
    if reading > READING_TOLERANCE_MPS2 {
        bail!(
            "{}: the ONNX reading and tract disagree by up to {reading:.3e} m/s² (tolerance {READING_TOLERANCE_MPS2:e})",
            onnx_path.display()
        );
    }
    let q = quantise(&actor, &calib, &cfg.quant)
        .with_context(|| format!("quantising {}", onnx_path.display()))?;
    let q = if cfg.command_lag.is_none() {
        q
    } else {
        q.with_command_lag(&actor, cfg.command_lag.clone())
            .with_context(|| format!("{}: the command lag", onnx_path.display()))?
    };
    let policy = q.policy().map_err(|e| anyhow::anyhow!("{e}"))?;
    let ngsim = open_loop(&policy, &calib.ngsim, &float_ngsim)?;
    let grid = open_loop(&policy, &calib.grid, &float_grid)?;
    let all_states: Vec<[f32; 4]> = calib.all().copied().collect();
    let all_float: Vec<f64> = float_ngsim.iter().chain(&float_grid).copied().collect();
    let all = open_loop(&policy, &all_states, &all_float)?;
    let goal = cfg.quant.max_error_goal_mps2;
    let error_sources = attribute(&actor, policy.header(), &all_states, &all_float);
    let worst_state_gain_per_lsb_mps2 = sensitivity(&actor, &all.worst_state);
    let (max_in, max_out) = calibration_maxima(&actor, calib.all());
    let header = policy.header();
    let layers = actor
        .layers
        .iter()
        .enumerate()
        .map(|(l, d)| {
            let spec = header.layers[l];
            let in_shift = header.layer_in_shift(l).unwrap_or(0);
            LayerQuant {
                n_in: d.n_in,
                n_out: d.n_out,
                weight_shift: spec.weight_shift,
                in_shift,
                out_shift: spec.out_shift,
                requant_shift: (spec.weight_shift + in_shift).saturating_sub(spec.out_shift),
                max_abs_weight: d.weights.iter().fold(0.0f32, |m, w| m.max(w.abs())),
                calib_max_output: max_out.get(l).copied().unwrap_or(0.0),
            }
        })
        .collect();
    let report = QuantReport {
        run,
        onnx: onnx_path.display().to_string(),
        hidden: actor.hidden(),
        output_range_mps2: [
            range.min_milli as f32 / 1000.0,
            range.max_milli as f32 / 1000.0,
        ],
        policy_id: format!("{:#010x}", policy.id()),
        blob_bytes: q.blob.bytes().len(),
        input_shift: header.input_shift,
        calib_max_input: max_in,
        layers,
        quant_config: cfg.quant,
        grid: cfg.grid.clone(),
        ngsim_source,
        reading_vs_tract_max_abs_diff_mps2: reading,
        open_loop: OpenLoop {
            all,
            ngsim,
            grid,
            goal_max_abs_err_mps2: goal,
            goal_met: all.max_abs_err_mps2 <= goal,
        },
        closed_loop: None,
        error_sources,
        worst_state_gain_per_lsb_mps2,
        domain: Some(header.domain.clone()),
        command_lag: header.command_lag.clone(),
    };
    drop(policy);
    Ok(Exported {
        actor,
        quantised: q,
        report,
    })
}

/// Names of the files [`write_outputs`] writes.
///
/// ```
/// assert_eq!(headway_policy_export::export::OUTPUT_FILES[0], "policy.hwp");
/// ```
pub const OUTPUT_FILES: [&str; 3] = ["policy.hwp", "quant_report.json", "quant_report.md"];

/// Writes `policy.hwp`, `quant_report.json` and `quant_report.md` into
/// `dir` (created if missing), each atomically.
///
/// ```
/// use headway_policy_export::{calib::Axis, export::{export, write_outputs, ExportConfig}, onnx, FloatActor};
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("actor.onnx");
/// std::fs::write(&path, onnx::write(&FloatActor::zeros(4, &[8])).unwrap()).unwrap();
/// let mut cfg = ExportConfig::default();
/// cfg.grid.gap_m = Axis { min: 1.0, max: 100.0, points: 3 };
/// let e = export(&path, &[], None, &cfg, serde_json::Value::Null).unwrap();
/// write_outputs(&dir.path().join("out"), &e.quantised.blob.bytes(), &e.report).unwrap();
/// assert!(dir.path().join("out/policy.hwp").is_file());
/// ```
pub fn write_outputs(dir: &Path, blob: &[u8], report: &QuantReport) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))?;
    write_atomic(&dir.join(OUTPUT_FILES[0]), blob)?;
    let mut json = serde_json::to_vec_pretty(report).context("cannot serialise the report")?;
    json.push(b'\n');
    write_atomic(&dir.join(OUTPUT_FILES[1]), &json)?;
    write_atomic(&dir.join(OUTPUT_FILES[2]), report.to_markdown().as_bytes())?;
    Ok(())
}
