//! Quantisation: a [`FloatActor`] to a `.hwp` blob with per-layer
//! fixed-point scales, and the open-loop error of the result.
//!
//! Scales (see `headway_firmware::policy::blob`, "Fixed-point scales"):
//! - the input shift and every hidden layer's `out_shift` come from the
//!   calibration states: the finest shift at which the largest normalised
//!   input (or ReLU activation) over the states, times
//!   [`QuantConfig::activation_headroom`], still fits the 24-bit activation
//!   range `±ACT_MAX` ([`shift_for`]);
//! - every layer's `weight_shift` comes from the weights: the finest at
//!   which weights fit `i32` and biases `±2^61`
//!   (`headway_firmware::policy::BlobSpec::fit_shifts`).
//!
//! No calibration state saturates an activation.
//!
//! What limits the maximum error is measured, not assumed: the report's
//! "where the error comes from" table ([`crate::attrib`]) gives the error
//! of every rounding stage alone, and `examples/quant_study.rs` what other
//! schemes would give, averaged over exact reparametrisations of the actor.
//! With blob format 2's 16-bit inputs, weights and activations every stage
//! alone was of the same order on the shipped actor (inputs, layer-0
//! activations and the weights of layers 0 and 1 at 0.014-0.025 m/s², 0.034
//! together) because the float policy is steep where the error peaks; no
//! 16-bit rescaling met 0.01. Format 3's 24-bit activations and 32-bit
//! weights leave the tanh head (its Q12 argument, its table and the
//! 0.001 m/s² command grid) as the only stage that matters.

use anyhow::{bail, ensure, Context, Result};
use headway_firmware::policy::blob::{ACT_MAX, MAX_SHIFT, OUTPUT_LIMIT_MILLI};
use headway_firmware::policy::{
    BlobBuilder, BlobError, BlobSpec, CommandLag, InputDomain, InputNorm, InputRange, LayerParams,
    OutputRange, Policy,
};
use serde::{Deserialize, Serialize};

use crate::actor::FloatActor;
use crate::calib::Calibration;

/// Quantisation settings. `Default`: headroom 1 (the largest calibration
/// value just fits) and the issue's goal of 0.01 m/s² maximum open-loop
/// error.
///
/// ```
/// let c = headway_policy_export::quant::QuantConfig::default();
/// assert_eq!(c.max_error_goal_mps2, 0.01);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QuantConfig {
    /// Factor on the largest calibration activation before its shift is
    /// chosen (≥ 1; larger leaves room for states outside the calibration set).
    pub activation_headroom: f64,
    /// Goal for the maximum open-loop error |a_fixed − a_float|, m/s².
    pub max_error_goal_mps2: f64,
}

impl Default for QuantConfig {
    fn default() -> Self {
        Self {
            activation_headroom: 1.0,
            max_error_goal_mps2: 0.01,
        }
    }
}

impl QuantConfig {
    /// Checks the values, naming the field at fault.
    ///
    /// ```
    /// let mut c = headway_policy_export::quant::QuantConfig::default();
    /// c.activation_headroom = 0.5;
    /// assert!(c.validate().unwrap_err().to_string().contains("activation_headroom"));
    /// ```
    pub fn validate(&self) -> Result<()> {
        ensure!(
            self.activation_headroom.is_finite() && self.activation_headroom >= 1.0,
            "activation_headroom must be ≥ 1, got {}",
            self.activation_headroom
        );
        ensure!(
            self.max_error_goal_mps2.is_finite() && self.max_error_goal_mps2 > 0.0,
            "max_error_goal_mps2 must be positive, got {}",
            self.max_error_goal_mps2
        );
        Ok(())
    }
}

/// The finest shift `s ≤ MAX_SHIFT` with `max_abs · 2^s ≤ ACT_MAX` (31 for 0).
///
/// ```
/// use headway_policy_export::quant::shift_for;
/// assert_eq!(shift_for(1.0), 22);   // 1.0 · 2^22 ≤ ACT_MAX = 2^23 - 1
/// assert_eq!(shift_for(7.9), 20);   // Q3.20
/// assert_eq!(shift_for(0.0), 31);
/// assert_eq!(shift_for(1.0e9), 0);
/// ```
pub fn shift_for(max_abs: f64) -> u8 {
    (0..=MAX_SHIFT)
        .rev()
        .find(|&s| max_abs * f64::from(1u32 << s) <= f64::from(ACT_MAX))
        .unwrap_or(0)
}

/// The firmware's input normalisation of an actor: `(x − offset) · (1 / scale)`.
///
/// ```
/// let n = headway_policy_export::quant::input_norm(&headway_policy_export::FloatActor::zeros(4, &[8]));
/// assert_eq!(n[0].scale, 1.0 / 25.0);
/// ```
pub fn input_norm(actor: &FloatActor) -> Vec<InputNorm> {
    actor
        .obs_offset
        .iter()
        .zip(&actor.obs_scale)
        .map(|(&offset, &s)| InputNorm {
            offset,
            scale: 1.0 / s,
        })
        .collect()
}

/// The blob's output range (milli-m/s²) of the actor's output map; the ends
/// must sit on the 0.001 m/s² grid of `AccelCmd` (within 1e-4 m/s²) and
/// inside ±20 m/s².
///
/// ```
/// let r = headway_policy_export::quant::output_range(&headway_policy_export::FloatActor::zeros(4, &[8])).unwrap();
/// assert_eq!((r.min_milli, r.max_milli), (-4000, 2000));
/// ```
pub fn output_range(actor: &FloatActor) -> Result<OutputRange> {
    let milli = |x: f32, what: &str| -> Result<i32> {
        let m = f64::from(x) * 1000.0;
        let r = m.round();
        ensure!(
            (m - r).abs() <= 0.1,
            "output map {what} = {x} m/s² is not a multiple of 0.001 m/s² (the AccelCmd resolution)"
        );
        ensure!(
            r.abs() <= f64::from(OUTPUT_LIMIT_MILLI),
            "output map {what} = {x} m/s² is outside ±{} m/s²",
            OUTPUT_LIMIT_MILLI / 1000
        );
        Ok(r as i32)
    };
    Ok(OutputRange {
        min_milli: milli(actor.output.min(), "min (centre − half_range)")?,
        max_milli: milli(actor.output.max(), "max (centre + half_range)")?,
    })
}

/// The input shift and the hidden layers' `out_shift`s.
///
/// ```
/// let s = headway_policy_export::quant::Shifts { input: 12, hidden_out: vec![10, 10] };
/// assert_eq!(s.hidden_out.len(), 2);
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shifts {
    /// Fractional bits of the quantised input.
    pub input: u8,
    /// Fractional bits of each hidden layer's output.
    pub hidden_out: Vec<u8>,
}

/// Largest |normalised input| (over all inputs) and largest |output| of
/// each layer (ReLU activations, then the tanh argument z) over `states`,
/// in `f64` (the firmware's `f32` normalisation for the inputs).
///
/// ```
/// let a = headway_policy_export::FloatActor::zeros(4, &[8]);
/// let (inp, layers) = headway_policy_export::quant::calibration_maxima(&a, [[50.0, 0.0, 0.0, 1.0]].iter());
/// assert_eq!(inp, 2.0); // 50 / 25
/// assert_eq!(layers, vec![0.0, 0.0]);
/// ```
pub fn calibration_maxima<'a>(
    actor: &FloatActor,
    states: impl Iterator<Item = &'a [f32; 4]>,
) -> (f64, Vec<f64>) {
    let norm = input_norm(actor);
    let mut inp = 0.0f64;
    let mut layers = vec![0.0f64; actor.layers.len()];
    for s in states {
        for (x, n) in s.iter().zip(&norm) {
            inp = inp.max(f64::from(n.apply(*x)).abs());
        }
        for (m, acts) in layers.iter_mut().zip(actor.activations_f64(s)) {
            *m = acts.iter().fold(*m, |a, &v| a.max(v.abs()));
        }
    }
    (inp, layers)
}

/// The calibrated shifts: [`shift_for`] of each maximum times `headroom`.
///
/// ```
/// let a = headway_policy_export::FloatActor::zeros(4, &[8]);
/// let s = headway_policy_export::quant::calibrated_shifts(&a, [[50.0, 0.0, 0.0, 1.0]].iter(), 1.0);
/// assert_eq!(s.input, 21); // 2.0 · 2^21 = 2^22 ≤ ACT_MAX
/// ```
pub fn calibrated_shifts<'a>(
    actor: &FloatActor,
    states: impl Iterator<Item = &'a [f32; 4]>,
    headroom: f64,
) -> Shifts {
    let (inp, layers) = calibration_maxima(actor, states);
    let n_hidden = layers.len().saturating_sub(1);
    Shifts {
        input: shift_for(inp * headroom),
        hidden_out: layers
            .iter()
            .take(n_hidden)
            .map(|&m| shift_for(m * headroom))
            .collect(),
    }
}

/// A blob in a 4-byte aligned buffer (the firmware loader reads it in place
/// and needs the parameter section aligned).
///
/// ```
/// let b = headway_policy_export::quant::AlignedBlob::new(&[1, 2, 3]);
/// assert_eq!(b.bytes(), &[1, 2, 3]);
/// assert_eq!(b.bytes().as_ptr() as usize % 4, 0);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AlignedBlob {
    buf: Vec<u8>,
    start: usize,
    len: usize,
}

impl AlignedBlob {
    /// Copies `bytes` to a 4-byte aligned address.
    ///
    /// ```
    /// assert!(headway_policy_export::quant::AlignedBlob::new(&[]).bytes().is_empty());
    /// ```
    pub fn new(bytes: &[u8]) -> Self {
        let mut buf = vec![0u8; bytes.len() + 3];
        let start = buf.as_ptr().align_offset(4).min(3);
        buf[start..start + bytes.len()].copy_from_slice(bytes);
        Self {
            buf,
            start,
            len: bytes.len(),
        }
    }

    /// The blob.
    ///
    /// ```
    /// assert_eq!(headway_policy_export::quant::AlignedBlob::new(&[9]).bytes(), &[9]);
    /// ```
    pub fn bytes(&self) -> &[u8] {
        &self.buf[self.start..self.start + self.len]
    }
}

/// A quantised actor: the blob spec (shapes, shifts) and the blob.
///
/// ```
/// use headway_policy_export::quant::{build, Shifts};
/// let a = headway_policy_export::FloatActor::zeros(4, &[8]);
/// let q = build(&a, &Shifts { input: 12, hidden_out: vec![10] }).unwrap();
/// assert_eq!(q.policy().unwrap().forward(&[10.0, 0.0, 30.0, 1.5]).unwrap().accel_milli, -1000);
/// ```
#[derive(Debug, Clone)]
pub struct Quantised {
    /// Shapes, shifts, normalisation and output range.
    pub spec: BlobSpec,
    /// The `.hwp` bytes.
    pub blob: AlignedBlob,
}

impl Quantised {
    /// The firmware policy reading the blob in place.
    ///
    /// ```
    /// # use headway_policy_export::quant::{build, Shifts};
    /// # let q = build(&headway_policy_export::FloatActor::zeros(4, &[8]), &Shifts { input: 12, hidden_out: vec![10] }).unwrap();
    /// assert_eq!(q.policy().unwrap().header().n_inputs, 4);
    /// ```
    pub fn policy(&self) -> Result<Policy<'_>, BlobError> {
        Policy::load(self.blob.bytes())
    }

    /// The same blob with `lag` as its command lag (the weights and shifts
    /// unchanged; `actor` must be the one quantised).
    ///
    /// ```
    /// # use headway_policy_export::quant::{build_with_domain, Shifts};
    /// use headway_firmware::policy::{CommandLag, InputDomain, InputRange, LagStage};
    /// let a = headway_policy_export::FloatActor::zeros(4, &[8]);
    /// let mut d = InputDomain::unbounded(4);
    /// d.time_gap_s = InputRange { min: 1.0, max: 2.0 };
    /// let q = build_with_domain(&a, &Shifts { input: 12, hidden_out: vec![10] }, d).unwrap();
    /// let lag = CommandLag::from_stages(&[LagStage { up_to_time_gap_ds: 20, alpha_milli: 250 }]).unwrap();
    /// let l = q.with_command_lag(&a, lag.clone()).unwrap();
    /// assert_eq!(l.policy().unwrap().header().command_lag, lag);
    /// assert_eq!(l.shifts(), q.shifts());
    /// ```
    pub fn with_command_lag(&self, actor: &FloatActor, lag: CommandLag) -> Result<Quantised> {
        let spec = self
            .spec
            .clone()
            .with_command_lag(lag)
            .map_err(|e| anyhow::anyhow!("the command lag does not fit the blob: {e}"))?;
        let params = layer_params(actor);
        blob_of(spec, &params)
    }

    /// The shifts this blob uses.
    ///
    /// ```
    /// # use headway_policy_export::quant::{build, Shifts};
    /// let s = Shifts { input: 12, hidden_out: vec![10] };
    /// let q = build(&headway_policy_export::FloatActor::zeros(4, &[8]), &s).unwrap();
    /// assert_eq!(q.shifts(), s);
    /// ```
    pub fn shifts(&self) -> Shifts {
        let n = self.spec.layers.len().saturating_sub(1);
        Shifts {
            input: self.spec.input_shift,
            hidden_out: self
                .spec
                .layers
                .iter()
                .take(n)
                .map(|l| l.out_shift)
                .collect(),
        }
    }
}

/// Builds the blob of `actor` with the given input and activation shifts;
/// the weight shifts are fitted to the weights
/// (`headway_firmware::policy::BlobSpec::fit_shifts`). The actor must have 4 inputs
/// `(v, Δv, S, T)` (the controller's state, docs/science.md §1).
///
/// ```
/// use headway_policy_export::quant::{build, Shifts};
/// let a = headway_policy_export::FloatActor::zeros(5, &[8]);
/// let err = build(&a, &Shifts { input: 12, hidden_out: vec![10] }).unwrap_err();
/// assert!(err.to_string().contains("5 inputs"));
/// ```
pub fn build(actor: &FloatActor, shifts: &Shifts) -> Result<Quantised> {
    build_with_domain(actor, shifts, InputDomain::unbounded(actor.n_inputs()))
}

/// [`build`] with `domain` as the blob's validated domain.
///
/// ```
/// use headway_policy_export::quant::{build_with_domain, Shifts};
/// use headway_firmware::policy::{InputDomain, InputRange};
/// let mut d = InputDomain::unbounded(4);
/// d.time_gap_s = InputRange { min: 1.0, max: 2.0 };
/// let a = headway_policy_export::FloatActor::zeros(4, &[8]);
/// let q = build_with_domain(&a, &Shifts { input: 12, hidden_out: vec![10] }, d.clone()).unwrap();
/// assert_eq!(q.policy().unwrap().header().domain, d);
/// ```
pub fn build_with_domain(
    actor: &FloatActor,
    shifts: &Shifts,
    domain: InputDomain,
) -> Result<Quantised> {
    actor.validate()?;
    if actor.n_inputs() != 4 {
        bail!(
            "the actor has {} inputs; the controller's policy takes 4: (v, Δv, S, T) (docs/science.md §1)",
            actor.n_inputs()
        );
    }
    let hidden = actor.hidden();
    ensure!(
        shifts.hidden_out.len() == hidden.len(),
        "{} activation shifts for {} hidden layers",
        shifts.hidden_out.len(),
        hidden.len()
    );
    let widths: Vec<u16> = hidden
        .iter()
        .map(|&w| u16::try_from(w).unwrap_or(u16::MAX))
        .collect();
    let mut spec = BlobSpec::new(&input_norm(actor), &widths, output_range(actor)?)
        .map_err(|e| anyhow::anyhow!("the actor does not fit the blob format: {e}"))?;
    spec.domain = domain;
    spec.input_shift = shifts.input;
    for (l, &s) in spec.layers.iter_mut().zip(&shifts.hidden_out) {
        l.out_shift = s;
    }
    let params = layer_params(actor);
    spec.fit_shifts(&params)
        .map_err(|e| anyhow::anyhow!("no fixed-point scale fits the weights: {e}"))?;
    blob_of(spec, &params)
}

/// `actor`'s weights and biases, layer by layer, as the builder takes them.
fn layer_params(actor: &FloatActor) -> Vec<LayerParams<'_>> {
    actor
        .layers
        .iter()
        .map(|d| LayerParams {
            weights: &d.weights,
            biases: &d.bias,
        })
        .collect()
}

/// The blob of `spec` (shifts fitted) with the weights `params`, checked by
/// the firmware's loader.
fn blob_of(spec: BlobSpec, params: &[LayerParams<'_>]) -> Result<Quantised> {
    let builder = BlobBuilder::new(&spec);
    let len = builder
        .blob_len()
        .map_err(|e| anyhow::anyhow!("blob size: {e}"))?;
    let mut bytes = vec![0u8; len];
    let n = builder
        .build(params, &mut bytes)
        .map_err(|e| anyhow::anyhow!("cannot build the blob: {e}"))?;
    bytes.truncate(n);
    let q = Quantised {
        spec,
        blob: AlignedBlob::new(&bytes),
    };
    q.policy()
        .map_err(|e| anyhow::anyhow!("the built blob fails the firmware's checks: {e}"))?;
    Ok(q)
}

/// The open-loop error |a_fixed − a_float| over a set of states, m/s².
///
/// ```
/// let e = headway_policy_export::quant::ErrorStats::default();
/// assert_eq!(e.states, 0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ErrorStats {
    /// States measured.
    pub states: usize,
    /// Largest error, m/s².
    pub max_abs_err_mps2: f64,
    /// Mean error, m/s².
    pub mean_abs_err_mps2: f64,
    /// The state `(v, Δv, S, T)` of the largest error.
    pub worst_state: [f32; 4],
    /// Float command at that state, m/s².
    pub worst_float_mps2: f64,
    /// Fixed-point command at that state, m/s².
    pub worst_fixed_mps2: f64,
}

/// [`ErrorStats`] of `policy` against the float commands `a_float` (one per
/// state).
///
/// ```
/// use headway_policy_export::quant::{build, open_loop, Shifts};
/// let a = headway_policy_export::FloatActor::zeros(4, &[8]);
/// let q = build(&a, &Shifts { input: 12, hidden_out: vec![10] }).unwrap();
/// let e = open_loop(&q.policy().unwrap(), &[[10.0, 0.0, 20.0, 1.5]], &[-1.0]).unwrap();
/// assert_eq!(e.max_abs_err_mps2, 0.0);
/// ```
pub fn open_loop(policy: &Policy<'_>, states: &[[f32; 4]], a_float: &[f64]) -> Result<ErrorStats> {
    ensure!(
        states.len() == a_float.len(),
        "{} states, {} float commands",
        states.len(),
        a_float.len()
    );
    let mut e = ErrorStats {
        states: states.len(),
        ..Default::default()
    };
    let mut sum = 0.0;
    for (k, (s, &f)) in states.iter().zip(a_float).enumerate() {
        let fixed = f64::from(
            policy
                .forward(s)
                .map_err(|err| anyhow::anyhow!("state {s:?}: {err}"))?
                .accel_milli,
        ) / 1000.0;
        let d = (fixed - f).abs();
        sum += d;
        if d > e.max_abs_err_mps2 || k == 0 {
            e.max_abs_err_mps2 = d;
            e.worst_state = *s;
            e.worst_float_mps2 = f;
            e.worst_fixed_mps2 = fixed;
        }
    }
    e.mean_abs_err_mps2 = sum / states.len().max(1) as f64;
    Ok(e)
}

/// Calibrates and builds: the blob of `actor` with the shifts of
/// [`calibrated_shifts`] over every calibration state (see the module doc).
///
/// ```
/// use headway_policy_export::{calib::{Axis, Calibration, GridConfig}, quant::{quantise, QuantConfig}};
/// let g = GridConfig { speed_mps: Axis { min: 0.0, max: 30.0, points: 4 },
///     rel_speed_mps: Axis { min: -5.0, max: 5.0, points: 3 },
///     gap_m: Axis { min: 1.0, max: 100.0, points: 4 }, ..Default::default() };
/// let calib = Calibration::new(&[], &g);
/// let q = quantise(&headway_policy_export::FloatActor::zeros(4, &[8]), &calib, &QuantConfig::default()).unwrap();
/// assert_eq!(q.shifts().input, 21); // |Δv| / 10 up to 2.5 (no-target state)
/// ```
pub fn quantise(actor: &FloatActor, calib: &Calibration, cfg: &QuantConfig) -> Result<Quantised> {
    cfg.validate()?;
    actor.validate()?;
    ensure!(calib.all().next().is_some(), "no calibration states");
    let shifts = calibrated_shifts(actor, calib.all(), cfg.activation_headroom);
    let domain = calibration_domain(calib).context("the calibration states' domain")?;
    build_with_domain(actor, &shifts, domain)
        .context("building the blob with the calibrated shifts")
}

/// Index of the desired time gap T in the state `(v, Δv, S, T)`.
const TIME_GAP_INPUT: usize = 3;

/// The validated domain of a blob calibrated on `calib`: per input, the
/// smallest and largest value over every calibration state (the states
/// the open-loop error is measured on); the time-gap range is that of T,
/// i.e. of the calibration's time gaps (`GridConfig::time_gaps_s`, the
/// training config's `env.time_gaps_s`).
///
/// ```
/// use headway_policy_export::{calib::{Calibration, EventRow, GridConfig}, quant::calibration_domain};
/// let rows = [EventRow { gap_m: 300.0, speed_mps: 10.0, rel_speed_mps: -12.0 }];
/// let d = calibration_domain(&Calibration::new(&rows, &GridConfig::default())).unwrap();
/// assert_eq!((d.inputs[2].min, d.inputs[2].max), (0.5, 300.0)); // the grid's 0.5 m, the row's 300 m
/// assert_eq!((d.inputs[1].min, d.inputs[1].max), (-12.0, 25.0)); // 25: the no-target state at v = 0
/// assert_eq!((d.time_gap_s.min, d.time_gap_s.max), (1.0, 2.0));
/// ```
pub fn calibration_domain(calib: &Calibration) -> Result<InputDomain> {
    let mut domain = InputDomain::unbounded(4);
    for (i, r) in domain.inputs.iter_mut().enumerate() {
        let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
        for s in calib.all() {
            min = min.min(s[i]);
            max = max.max(s[i]);
        }
        ensure!(
            min.is_finite() && max.is_finite(),
            "input {i}: no finite calibration value"
        );
        *r = InputRange { min, max };
    }
    domain.time_gap_s = domain.inputs[TIME_GAP_INPUT];
    domain
        .validate(4)
        .map_err(|e| anyhow::anyhow!("the calibration's time gaps give no valid range: {e:?}"))?;
    Ok(domain)
}
