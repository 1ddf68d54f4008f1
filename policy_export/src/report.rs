//! The quantisation report (`quant_report.json` and `quant_report.md`).

use serde::{Deserialize, Serialize};

use crate::attrib::{StageError, WIRE_LSB};
use crate::calib::GridConfig;
use crate::quant::{ErrorStats, QuantConfig};

/// One layer of the blob as quantised.
///
/// ```
/// let l = headway_policy_export::report::LayerQuant { n_in: 4, n_out: 64, weight_shift: 14, in_shift: 13,
///     out_shift: 12, requant_shift: 15, max_abs_weight: 0.5, calib_max_output: 3.2 };
/// assert_eq!(l.requant_shift, l.weight_shift + l.in_shift - l.out_shift);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LayerQuant {
    /// Inputs.
    pub n_in: usize,
    /// Outputs.
    pub n_out: usize,
    /// Fractional bits of the weights.
    pub weight_shift: u8,
    /// Fractional bits of the activations read.
    pub in_shift: u8,
    /// Fractional bits of the output (12 = Q12 for the tanh argument z).
    pub out_shift: u8,
    /// Right shift from the 64-bit accumulator to the output.
    pub requant_shift: u8,
    /// Largest |weight|.
    pub max_abs_weight: f32,
    /// Largest |output| over the calibration states (ReLU activation, or z
    /// for the last layer).
    pub calib_max_output: f64,
}

/// The open-loop error over the calibration states and its two parts.
///
/// ```
/// let o = headway_policy_export::report::OpenLoop::default();
/// assert!(!o.goal_met);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct OpenLoop {
    /// Every calibration state.
    pub all: ErrorStats,
    /// The NGSIM test states.
    pub ngsim: ErrorStats,
    /// The envelope grid.
    pub grid: ErrorStats,
    /// The goal for `all.max_abs_err_mps2`, m/s².
    pub goal_max_abs_err_mps2: f64,
    /// Whether it is met.
    pub goal_met: bool,
}

/// Closed-loop divergence between the float policy and the firmware
/// controller (envelope off) over a set of events (filled by the host's
/// `headway export`, which owns the environment dynamics of docs/science.md §1).
///
/// ```
/// let c = headway_policy_export::report::ClosedLoop::default();
/// assert_eq!(c.episodes, 0);
/// ```
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ClosedLoop {
    /// The events file.
    pub events_file: String,
    /// Events followed.
    pub events: usize,
    /// Time gaps each event is followed at, s.
    pub time_gaps_s: Vec<f64>,
    /// Episodes (events × time gaps).
    pub episodes: usize,
    /// Steps compared.
    pub steps: usize,
    /// The controller's safety envelope (always `false` here: the pure policy).
    pub envelope_enabled: bool,
    /// Largest |v_float − v_fixed| over every step, m/s.
    pub max_speed_diff_mps: f64,
    /// Largest |S_float − S_fixed| over every step, m.
    pub max_gap_diff_m: f64,
    /// Mean over episodes of the episode's largest speed difference, m/s.
    pub mean_episode_max_speed_diff_mps: f64,
    /// Mean over episodes of the episode's largest gap difference, m.
    pub mean_episode_max_gap_diff_m: f64,
    /// Largest |a_float − a_fixed| between the commands of the two loops
    /// (each in its own state), m/s².
    pub max_command_diff_mps2: f64,
    /// Event id and time gap of the largest gap difference.
    pub worst_episode: String,
    /// Episodes that collided with the float policy.
    pub collisions_float: usize,
    /// Episodes that collided with the firmware controller.
    pub collisions_fixed: usize,
}

/// `quant_report.json`.
///
/// ```
/// let r = headway_policy_export::report::QuantReport::default();
/// assert!(r.to_markdown().contains("open-loop"));
/// ```
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct QuantReport {
    /// Provenance (tool, command, version, seed, config) of whoever wrote it.
    pub run: serde_json::Value,
    /// The ONNX actor read.
    pub onnx: String,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Output range of the tanh head, m/s².
    pub output_range_mps2: [f32; 2],
    /// The blob's `PolicyId` (CRC-32), hex.
    pub policy_id: String,
    /// Blob size in bytes.
    pub blob_bytes: usize,
    /// Fractional bits of the quantised input.
    pub input_shift: u8,
    /// Largest |normalised input| over the calibration states.
    pub calib_max_input: f64,
    /// The layers.
    pub layers: Vec<LayerQuant>,
    /// Quantisation settings.
    pub quant_config: QuantConfig,
    /// The calibration grid and time gaps.
    pub grid: GridConfig,
    /// Where the NGSIM calibration states came from (`None`: grid only).
    pub ngsim_source: Option<String>,
    /// Largest |FloatActor − tract| over the calibration states, m/s²: how
    /// well the ONNX reading matches tract's own (must be tiny).
    pub reading_vs_tract_max_abs_diff_mps2: f64,
    /// |a_fixed − a_float| with a_float from the tract reference.
    pub open_loop: OpenLoop,
    /// Float policy vs firmware controller in closed loop (host only).
    pub closed_loop: Option<ClosedLoop>,
    /// Where the open-loop error comes from: every rounding stage alone
    /// over all calibration states ([`crate::attrib::attribute`]).
    #[serde(default)]
    pub error_sources: Vec<StageError>,
    /// How far the float command moves per wire LSB of `(v, Δv, S, T)`
    /// ([`WIRE_LSB`]) at the worst state, m/s² ([`crate::attrib::sensitivity`]).
    #[serde(default)]
    pub worst_state_gain_per_lsb_mps2: [f64; 4],
    /// The validated domain written into the blob (per input `[min, max]`
    /// over the calibration states, and the time-gap range), which the ECU
    /// enforces.
    #[serde(default)]
    pub domain: Option<headway_firmware::policy::InputDomain>,
    /// The command lag written into the blob (no stages: none), which the
    /// ECU applies between the network and the envelope.
    #[serde(default)]
    pub command_lag: headway_firmware::policy::CommandLag,
}

impl QuantReport {
    /// A short human-readable summary (`quant_report.md`).
    ///
    /// ```
    /// let md = headway_policy_export::report::QuantReport::default().to_markdown();
    /// assert!(md.starts_with("# Quantisation report"));
    /// ```
    pub fn to_markdown(&self) -> String {
        let o = &self.open_loop;
        let mut s = String::new();
        s.push_str("# Quantisation report\n\n");
        s.push_str(&format!(
            "Actor `{}`: 4-{}-1, tanh head on [{}, {}] m/s². Blob: {} bytes, PolicyId {}.\n\n",
            self.onnx,
            self.hidden
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join("-"),
            self.output_range_mps2[0],
            self.output_range_mps2[1],
            self.blob_bytes,
            self.policy_id
        ));
        s.push_str(&format!(
            "Calibration: {} NGSIM states ({}), {} grid states. ONNX reading vs tract: max {:.2e} m/s².\n\n",
            o.ngsim.states,
            self.ngsim_source.as_deref().unwrap_or("none"),
            o.grid.states,
            self.reading_vs_tract_max_abs_diff_mps2
        ));
        if let Some(d) = &self.domain {
            s.push_str("## Validated domain (in the blob; the ECU clamps T into its range and falls back outside the others)\n\n| input | min | max |\n|---|---|---|\n");
            let names = ["v (m/s)", "Δv (m/s)", "S (m)", "T (s)"];
            for (i, r) in d.inputs.iter().enumerate() {
                let name = names
                    .get(i)
                    .map_or_else(|| format!("input {i}"), |n| n.to_string());
                s.push_str(&format!("| {name} | {} | {} |\n", r.min, r.max));
            }
            s.push_str(&format!(
                "\nTime gaps T: [{}, {}] s.\n\n",
                d.time_gap_s.min, d.time_gap_s.max
            ));
        }
        if !self.command_lag.is_none() {
            s.push_str("## Command lag (in the blob; `docs/science.md` §9.11)\n\n| T up to (s) | α |\n|---|---|\n");
            for st in &self.command_lag.stages {
                s.push_str(&format!(
                    "| {:.1} | {:.3} |\n",
                    st.up_to_time_gap_s(),
                    st.alpha()
                ));
            }
            s.push('\n');
        }
        s.push_str("## Fixed-point scales\n\n| layer | shape | weight shift | in shift | out shift | max abs weight | calib max output |\n|---|---|---|---|---|---|---|\n");
        s.push_str(&format!(
            "| input | {} | | | {} | | {:.3} |\n",
            self.layers.first().map_or(0, |l| l.n_in),
            self.input_shift,
            self.calib_max_input
        ));
        for (k, l) in self.layers.iter().enumerate() {
            s.push_str(&format!(
                "| {k} | {}×{} | {} | {} | {} | {:.4} | {:.3} |\n",
                l.n_out,
                l.n_in,
                l.weight_shift,
                l.in_shift,
                l.out_shift,
                l.max_abs_weight,
                l.calib_max_output
            ));
        }
        s.push_str("\n## open-loop error |a_fixed − a_float| (m/s²)\n\n| states | count | max | mean |\n|---|---|---|---|\n");
        for (name, e) in [("all", &o.all), ("NGSIM", &o.ngsim), ("grid", &o.grid)] {
            s.push_str(&format!(
                "| {name} | {} | {:.5} | {:.6} |\n",
                e.states, e.max_abs_err_mps2, e.mean_abs_err_mps2
            ));
        }
        s.push_str(&format!(
            "\nGoal max ≤ {} m/s²: {}. Worst state (v, Δv, S, T) = {:?}: float {:.5}, fixed {:.3}.\n",
            o.goal_max_abs_err_mps2,
            if o.goal_met { "met" } else { "NOT met" },
            o.all.worst_state,
            o.all.worst_float_mps2,
            o.all.worst_fixed_mps2
        ));
        if !self.error_sources.is_empty() {
            s.push_str("\n## Where the error comes from (each rounding stage alone, all states)\n\n| stage | max | mean | worst state (v, Δv, S, T) |\n|---|---|---|---|\n");
            for e in &self.error_sources {
                s.push_str(&format!(
                    "| {} | {:.5} | {:.6} | {:?} |\n",
                    e.stage, e.max_abs_err_mps2, e.mean_abs_err_mps2, e.worst_state
                ));
            }
            let g = &self.worst_state_gain_per_lsb_mps2;
            s.push_str(&format!(
                "\nAt the worst state the float command moves by {:.4} / {:.4} / {:.4} / {:.4} m/s² per wire LSB of v / Δv / S / T ({:?} m/s, m/s, m, s).\n",
                g[0], g[1], g[2], g[3], WIRE_LSB
            ));
        }
        match &self.closed_loop {
            None => s.push_str("\nClosed loop: not measured (`headway export` measures it with the environment of docs/science.md §1).\n"),
            Some(c) => s.push_str(&format!(
                "\n## Closed loop, float policy vs firmware controller (envelope off)\n\n\
                 {} events × T = {:?} s ({} episodes, {} steps, `{}`): max |Δv| {:.4} m/s, max |ΔS| {:.4} m \
                 (worst: {}), mean per-episode max |Δv| {:.4} m/s, |ΔS| {:.4} m; max command difference {:.4} m/s². \
                 Collisions: float {}, firmware {}.\n",
                c.events, c.time_gaps_s, c.episodes, c.steps, c.events_file, c.max_speed_diff_mps,
                c.max_gap_diff_m, c.worst_episode, c.mean_episode_max_speed_diff_mps,
                c.mean_episode_max_gap_diff_m, c.max_command_diff_mps2, c.collisions_float, c.collisions_fixed
            )),
        }
        s
    }
}
