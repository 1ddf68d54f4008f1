//! [`BlobBuilder`]: float weights plus chosen shifts to a `.hwp` blob, without
//! allocation (it writes into the caller's buffer). Used by the tests and by
//! `policy_export`.

use super::blob::{
    stride, validate_header, BlobError, BlobHeader, InputNorm, LayerSpec, OutputRange, BIAS_MAX,
    BLOB_CRC, FORMAT_VERSION, MAGIC, MAX_INPUTS, MAX_SHIFT, MAX_WIDTH, PARAMS_ALIGN, PREAMBLE_LEN,
    WIRE_MAX_LAYERS, Z_SHIFT,
};
use super::command_lag::CommandLag;
use super::domain::InputDomain;
use heapless::Vec;
use serde::{Deserialize, Serialize};

/// Default fractional bits of the quantised network input (Q3.20 in 24
/// bits: normalised inputs in `[-8, 8)`).
///
/// ```
/// assert_eq!(headway_firmware::policy::builder::DEFAULT_INPUT_SHIFT, 20);
/// ```
pub const DEFAULT_INPUT_SHIFT: u8 = 20;
/// Default fractional bits of weights (Q4.27 in `i32`: `|w| < 16`).
///
/// ```
/// assert_eq!(headway_firmware::policy::builder::DEFAULT_WEIGHT_SHIFT, 27);
/// ```
pub const DEFAULT_WEIGHT_SHIFT: u8 = 27;
/// Default fractional bits of hidden activations (Q5.18 in 24 bits:
/// `[0, 32)`).
///
/// ```
/// assert_eq!(headway_firmware::policy::builder::DEFAULT_HIDDEN_SHIFT, 18);
/// ```
pub const DEFAULT_HIDDEN_SHIFT: u8 = 18;

/// Everything about a blob except its parameters: normalisation, shapes,
/// shifts and the output range.
///
/// ```
/// use headway_firmware::policy::BlobSpec;
/// let s = BlobSpec::spec_default(&[64, 64]).unwrap();
/// assert_eq!(s.layers.len(), 3);
/// assert_eq!(s.norm[0].scale, 1.0 / 25.0);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlobSpec {
    /// Fractional bits of the quantised input.
    pub input_shift: u8,
    /// One normalisation per input (its length is the number of inputs).
    pub norm: Vec<InputNorm, MAX_INPUTS>,
    /// The layers, input side first; the last has one output and
    /// `out_shift` = [`Z_SHIFT`].
    pub layers: Vec<LayerSpec, WIRE_MAX_LAYERS>,
    /// The range the tanh head maps onto.
    pub output: OutputRange,
    /// The validated domain written into the blob ([`InputDomain::unbounded`]
    /// unless set, e.g. with [`BlobSpec::with_domain`]).
    pub domain: InputDomain,
    /// The command lag written into the blob ([`CommandLag::none`] unless
    /// set with [`BlobSpec::with_command_lag`]).
    pub command_lag: CommandLag,
}

/// The docs/science.md §2b observation scaling `(v/25, Δv/10, S/100, T/2)` as
/// [`InputNorm`]s (offsets 0).
///
/// ```
/// let n = headway_firmware::policy::builder::spec_norm();
/// assert_eq!(n[3].apply(2.0), 1.0);
/// ```
pub fn spec_norm() -> [InputNorm; 4] {
    [25.0f32, 10.0, 100.0, 2.0].map(|d| InputNorm {
        offset: 0.0,
        scale: 1.0 / d,
    })
}

impl BlobSpec {
    /// The car-following actor: 4 inputs with the docs/science.md §2b scaling, the given
    /// hidden widths, one output, the default shifts and the spec output range
    /// `[-4, 2]` m/s².
    ///
    /// ```
    /// use headway_firmware::policy::{BlobSpec, BuildError};
    /// assert!(BlobSpec::spec_default(&[256, 256]).is_ok());
    /// assert_eq!(BlobSpec::spec_default(&[0]).unwrap_err(),
    ///            BuildError::Spec(headway_firmware::policy::BlobError::BadWidth { layer: 0, width: 0 }));
    /// ```
    pub fn spec_default(hidden: &[u16]) -> Result<Self, BuildError> {
        Self::new(&spec_norm(), hidden, OutputRange::default())
    }

    /// Inputs with the given normalisation, the given hidden widths, one
    /// output, the default shifts. Checked like a blob header.
    ///
    /// ```
    /// use headway_firmware::policy::{BlobSpec, InputNorm, OutputRange};
    /// let n = [InputNorm { offset: 0.0, scale: 1.0 }; 2];
    /// let s = BlobSpec::new(&n, &[16], OutputRange::default()).unwrap();
    /// assert_eq!(s.norm.len(), 2);
    /// ```
    pub fn new(
        norm: &[InputNorm],
        hidden: &[u16],
        output: OutputRange,
    ) -> Result<Self, BuildError> {
        let norm = Vec::from_slice(norm).map_err(|_| {
            BuildError::Spec(BlobError::BadInputCount(
                u16::try_from(norm.len()).unwrap_or(u16::MAX),
            ))
        })?;
        let mut layers = Vec::new();
        for &n_out in hidden {
            layers
                .push(LayerSpec {
                    n_out,
                    weight_shift: DEFAULT_WEIGHT_SHIFT,
                    out_shift: DEFAULT_HIDDEN_SHIFT,
                })
                .map_err(|_| {
                    BuildError::Spec(BlobError::TooManyLayers {
                        hidden: hidden.len(),
                    })
                })?;
        }
        layers
            .push(LayerSpec {
                n_out: 1,
                weight_shift: DEFAULT_WEIGHT_SHIFT,
                out_shift: Z_SHIFT,
            })
            .map_err(|_| {
                BuildError::Spec(BlobError::TooManyLayers {
                    hidden: hidden.len(),
                })
            })?;
        let domain = InputDomain::unbounded(norm.len());
        let spec = Self {
            input_shift: DEFAULT_INPUT_SHIFT,
            norm,
            layers,
            output,
            domain,
            command_lag: CommandLag::none(),
        };
        validate_header(&spec.header()).map_err(BuildError::Spec)?;
        Ok(spec)
    }

    /// The blob header this spec gives.
    ///
    /// ```
    /// let s = headway_firmware::policy::BlobSpec::spec_default(&[8]).unwrap();
    /// assert_eq!(s.header().n_inputs, 4);
    /// ```
    pub fn header(&self) -> BlobHeader {
        BlobHeader {
            n_inputs: u16::try_from(self.norm.len()).unwrap_or(u16::MAX),
            input_shift: self.input_shift,
            norm: self.norm.clone(),
            layers: self.layers.clone(),
            output: self.output,
            domain: self.domain.clone(),
            command_lag: self.command_lag.clone(),
        }
    }

    /// This spec with `domain` as its validated domain, checked like a blob
    /// header.
    ///
    /// ```
    /// use headway_firmware::policy::{BlobError, BlobSpec, BuildError, InputDomain, InputRange};
    /// let mut d = InputDomain::unbounded(4);
    /// d.time_gap_s = InputRange { min: 1.0, max: 2.0 };
    /// let s = BlobSpec::spec_default(&[8]).unwrap().with_domain(d).unwrap();
    /// assert_eq!(s.domain.time_gap_limits_ds(), Some((10, 20)));
    /// let e = BlobSpec::spec_default(&[8]).unwrap().with_domain(InputDomain::unbounded(3));
    /// assert!(matches!(e, Err(BuildError::Spec(BlobError::BadDomain(_)))));
    /// ```
    pub fn with_domain(mut self, domain: InputDomain) -> Result<Self, BuildError> {
        self.domain = domain;
        validate_header(&self.header()).map_err(BuildError::Spec)?;
        Ok(self)
    }

    /// This spec with `lag` as its command lag, checked like a blob header
    /// (against the spec's domain: set that first).
    ///
    /// ```
    /// use headway_firmware::policy::{BlobSpec, CommandLag, InputDomain, InputRange, LagStage};
    /// let mut d = InputDomain::unbounded(4);
    /// d.time_gap_s = InputRange { min: 1.0, max: 2.0 };
    /// let s = BlobSpec::spec_default(&[8]).unwrap().with_domain(d).unwrap();
    /// let short = CommandLag::from_stages(&[LagStage { up_to_time_gap_ds: 15, alpha_milli: 300 }]).unwrap();
    /// assert!(s.clone().with_command_lag(short).is_err()); // T 1.6-2.0 s has no stage
    /// let lag = CommandLag::from_stages(&[LagStage { up_to_time_gap_ds: 20, alpha_milli: 300 }]).unwrap();
    /// assert_eq!(s.with_command_lag(lag).unwrap().command_lag.alpha_milli(20), 300);
    /// ```
    pub fn with_command_lag(mut self, lag: CommandLag) -> Result<Self, BuildError> {
        self.command_lag = lag;
        validate_header(&self.header()).map_err(BuildError::Spec)?;
        Ok(self)
    }

    /// Sets every layer's `weight_shift` to the finest (largest) value at
    /// which `layers` build: weights fit i32, biases fit ±[`BIAS_MAX`] and the
    /// requantisation shift is in range (see [`super::blob`], "No overflow"). Layers are fitted input side first
    /// (a layer's bias scale depends on the previous layer's `out_shift`, not
    /// on its `weight_shift`, so the order does not matter).
    ///
    /// ```
    /// use headway_firmware::policy::{BlobSpec, LayerParams};
    /// let mut s = BlobSpec::spec_default(&[2]).unwrap();
    /// let (w1, b1) = ([0.5f32; 8], [0.1f32; 2]);
    /// let (w2, b2) = ([3.0f32; 2], [0.0f32; 1]);
    /// let l = [LayerParams { weights: &w1, biases: &b1 }, LayerParams { weights: &w2, biases: &b2 }];
    /// s.fit_shifts(&l).unwrap();
    /// // Shift 31: 0.5 · 2^31 fits i32 and the bias 0.1 · 2^(31 + 20) fits ±2^61.
    /// assert_eq!(s.layers[0].weight_shift, 31);
    /// // Shift 30: 3.0 · 2^30 does not fit i32.
    /// assert_eq!(s.layers[1].weight_shift, 29);
    /// ```
    pub fn fit_shifts(&mut self, layers: &[LayerParams<'_>]) -> Result<(), BuildError> {
        let header = self.header();
        if layers.len() != header.layers.len() {
            return Err(BuildError::LayerCount {
                expected: header.layers.len(),
                got: layers.len(),
            });
        }
        for (l, (spec, p)) in self.layers.iter_mut().zip(layers).enumerate() {
            let n_in = header.layer_inputs(l).unwrap_or(0);
            let s_in = header.layer_in_shift(l).unwrap_or(0);
            if p.weights.len() != n_in.saturating_mul(usize::from(spec.n_out))
                || p.biases.len() != usize::from(spec.n_out)
            {
                return Err(BuildError::ParamCount { layer: l });
            }
            let fits = |ws: u8| -> bool {
                let bias_shift = ws.saturating_add(s_in);
                let Some(r) = bias_shift.checked_sub(spec.out_shift) else {
                    return false;
                };
                if r > super::blob::MAX_REQUANT_SHIFT {
                    return false;
                }
                p.biases
                    .iter()
                    .all(|&b| quantise(b, bias_shift, BIAS_MAX).is_some())
                    && p.weights
                        .iter()
                        .all(|&w| quantise(w, ws, i64::from(i32::MAX)).is_some())
            };
            spec.weight_shift = (0..=MAX_SHIFT)
                .rev()
                .find(|&ws| fits(ws))
                .ok_or(BuildError::WeightRange { layer: l })?;
        }
        Ok(())
    }

    /// Number of inputs of layer `l`.
    ///
    /// ```
    /// let s = headway_firmware::policy::BlobSpec::spec_default(&[8]).unwrap();
    /// assert_eq!((s.layer_inputs(0), s.layer_inputs(1)), (Some(4), Some(8)));
    /// ```
    pub fn layer_inputs(&self, l: usize) -> Option<usize> {
        self.header().layer_inputs(l)
    }
}

/// The float parameters of one layer.
///
/// ```
/// let w = [0.5f32; 8];
/// let b = [0.0f32; 2];
/// let p = headway_firmware::policy::LayerParams { weights: &w, biases: &b };
/// assert_eq!(p.weights.len(), 8);
/// ```
#[derive(Debug, Clone, Copy)]
pub struct LayerParams<'a> {
    /// `n_out × n_in` weights, row-major (`weights[j * n_in + i]` multiplies
    /// input `i` for output `j`; PyTorch's `Linear.weight` layout).
    pub weights: &'a [f32],
    /// `n_out` biases.
    pub biases: &'a [f32],
}

/// Why a blob could not be built.
///
/// ```
/// use headway_firmware::policy::{BlobBuilder, BlobSpec, BuildError, LayerParams};
/// let spec = BlobSpec::spec_default(&[2]).unwrap();
/// let mut out = [0u8; 256];
/// assert_eq!(BlobBuilder::new(&spec).build(&[], &mut out), Err(BuildError::LayerCount { expected: 2, got: 0 }));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BuildError {
    /// The spec would give a blob the loader refuses.
    Spec(BlobError),
    /// Number of [`LayerParams`] differs from the paper's layers.
    LayerCount {
        /// Layers in the spec.
        expected: usize,
        /// Parameter sets given.
        got: usize,
    },
    /// Weight or bias count of a layer differs from its shape.
    ParamCount {
        /// Layer index.
        layer: usize,
    },
    /// A weight or bias is NaN or infinite.
    NonFinite {
        /// Layer index.
        layer: usize,
    },
    /// A weight does not fit i32 at the layer's `weight_shift`.
    WeightRange {
        /// Layer index.
        layer: usize,
    },
    /// A bias is beyond ±[`BIAS_MAX`] in accumulator units.
    BiasRange {
        /// Layer index.
        layer: usize,
    },
    /// The output buffer is too small.
    BufferTooSmall,
}

impl core::fmt::Display for BuildError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Spec(e) => write!(f, "blob spec: {e}"),
            Self::LayerCount { expected, got } => {
                write!(f, "{got} layer parameter sets for {expected} layers")
            }
            Self::ParamCount { layer } => write!(f, "layer {layer}: wrong weight or bias count"),
            Self::NonFinite { layer } => write!(f, "layer {layer}: non-finite weight or bias"),
            Self::WeightRange { layer } => {
                write!(f, "layer {layer}: weight out of i32 range at its shift")
            }
            Self::BiasRange { layer } => write!(f, "layer {layer}: bias beyond ±2^61"),
            Self::BufferTooSmall => write!(f, "output buffer too small for the blob"),
        }
    }
}

/// `round(x · 2^shift)` half away from zero, in `f64` (`None` if not finite
/// or outside `[-limit, limit]`).
fn quantise(x: f32, shift: u8, limit: i64) -> Option<i64> {
    // A power of two converts to f64 exactly.
    let s = f64::from(x) * (1u64 << shift.min(63)) as f64;
    if !s.is_finite() {
        return None;
    }
    let r = if s >= 0.0 { s + 0.5 } else { s - 0.5 };
    if r.abs() > limit as f64 + 0.5 {
        return None;
    }
    let q = r as i64;
    (q.abs() <= limit).then_some(q)
}

/// The largest `weight_shift ≤ MAX_SHIFT` at which every weight quantises
/// into i32, biases ignored (see [`BlobSpec::fit_shifts`] for the full fit);
/// `None` if none does or a weight is not finite.
///
/// ```
/// use headway_firmware::policy::builder::fit_weight_shift;
/// assert_eq!(fit_weight_shift(&[0.5, -0.25]), Some(31)); // 0.5 · 2^31 = 2^30
/// assert_eq!(fit_weight_shift(&[5.68]), Some(28)); // 5.68 · 2^28 ≈ 1.52e9
/// assert_eq!(fit_weight_shift(&[1000.0]), Some(21));
/// assert_eq!(fit_weight_shift(&[1.0e10]), None);
/// ```
pub fn fit_weight_shift(weights: &[f32]) -> Option<u8> {
    (0..=MAX_SHIFT).rev().find(|&s| {
        weights
            .iter()
            .all(|&w| quantise(w, s, i64::from(i32::MAX)).is_some())
    })
}

/// Writes a `.hwp` blob (layout in [`super::blob`]) into a caller's buffer.
///
/// ```
/// use headway_firmware::policy::{AlignedBuf, BlobBuilder, BlobSpec, LayerParams, Policy};
/// let spec = BlobSpec::spec_default(&[2]).unwrap();
/// let (w1, b1) = ([0.1f32; 8], [0.0f32; 2]);
/// let (w2, b2) = ([1.0f32; 2], [0.0f32; 1]);
/// let layers = [LayerParams { weights: &w1, biases: &b1 }, LayerParams { weights: &w2, biases: &b2 }];
/// let mut buf = AlignedBuf([0u8; 256]);
/// let n = BlobBuilder::new(&spec).build(&layers, &mut buf.0).unwrap();
/// assert!(Policy::load(&buf.0[..n]).is_ok());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct BlobBuilder<'s> {
    spec: &'s BlobSpec,
}

/// A cursor over the output buffer.
struct Writer<'o> {
    out: &'o mut [u8],
    pos: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) -> Result<(), BuildError> {
        let end = self
            .pos
            .checked_add(bytes.len())
            .ok_or(BuildError::BufferTooSmall)?;
        self.out
            .get_mut(self.pos..end)
            .ok_or(BuildError::BufferTooSmall)?
            .copy_from_slice(bytes);
        self.pos = end;
        Ok(())
    }
}

impl<'s> BlobBuilder<'s> {
    /// A builder for `spec`.
    ///
    /// ```
    /// let s = headway_firmware::policy::BlobSpec::spec_default(&[8]).unwrap();
    /// let _b = headway_firmware::policy::BlobBuilder::new(&s);
    /// ```
    pub fn new(spec: &'s BlobSpec) -> Self {
        Self { spec }
    }

    /// Size in bytes of the blob [`BlobBuilder::build`] writes.
    ///
    /// ```
    /// let s = headway_firmware::policy::BlobSpec::spec_default(&[64, 64]).unwrap();
    /// let n = headway_firmware::policy::BlobBuilder::new(&s).blob_len().unwrap();
    /// assert!(n > 4 * (64 * 4 + 64 * 64 + 64));
    /// ```
    pub fn blob_len(&self) -> Result<usize, BuildError> {
        let header = self.spec.header();
        validate_header(&header).map_err(BuildError::Spec)?;
        let h = postcard::experimental::serialized_size(&header)
            .map_err(|_| BuildError::BufferTooSmall)?;
        let p = PREAMBLE_LEN
            .checked_add(h)
            .map(|v| v.next_multiple_of(PARAMS_ALIGN))
            .ok_or(BuildError::BufferTooSmall)?;
        header
            .params_len()
            .and_then(|l| p.checked_add(l))
            .and_then(|v| v.checked_add(4))
            .ok_or(BuildError::BufferTooSmall)
    }

    /// Quantises `layers` (one per spec layer) and writes the blob into
    /// `out`, returning its length. The blob loads only from a 4-byte aligned
    /// address (see [`super::blob`], "Alignment").
    ///
    /// ```
    /// # use headway_firmware::policy::{BlobBuilder, BlobSpec, BuildError, LayerParams};
    /// let spec = BlobSpec::spec_default(&[2]).unwrap();
    /// let (w1, b1) = ([0.1f32; 8], [0.0f32; 2]);
    /// let (w2, b2) = ([1.0f32; 2], [0.0f32; 1]);
    /// let layers = [LayerParams { weights: &w1, biases: &b1 }, LayerParams { weights: &w2, biases: &b2 }];
    /// let mut small = [0u8; 16];
    /// assert_eq!(BlobBuilder::new(&spec).build(&layers, &mut small), Err(BuildError::BufferTooSmall));
    /// ```
    pub fn build(&self, layers: &[LayerParams<'_>], out: &mut [u8]) -> Result<usize, BuildError> {
        let header = self.spec.header();
        validate_header(&header).map_err(BuildError::Spec)?;
        if layers.len() != header.layers.len() {
            return Err(BuildError::LayerCount {
                expected: header.layers.len(),
                got: layers.len(),
            });
        }
        let mut w = Writer { out, pos: 0 };
        w.put(&MAGIC)?;
        w.put(&FORMAT_VERSION.to_le_bytes())?;
        let used = postcard::to_slice(&header, w.out.get_mut(w.pos..).unwrap_or(&mut []))
            .map_err(|_| BuildError::BufferTooSmall)?
            .len();
        w.pos = w.pos.saturating_add(used);
        while w.pos & (PARAMS_ALIGN - 1) != 0 {
            w.put(&[0])?;
        }
        for (l, (spec, params)) in header.layers.iter().zip(layers).enumerate() {
            let n_in = header.layer_inputs(l).unwrap_or(0);
            let n_out = usize::from(spec.n_out);
            if params.weights.len() != n_in.saturating_mul(n_out) || params.biases.len() != n_out {
                return Err(BuildError::ParamCount { layer: l });
            }
            let bias_shift = spec
                .weight_shift
                .saturating_add(header.layer_in_shift(l).unwrap_or(0));
            let mut bias_q = [0i64; MAX_WIDTH];
            for (slot, &b) in bias_q.iter_mut().zip(params.biases) {
                if !b.is_finite() {
                    return Err(BuildError::NonFinite { layer: l });
                }
                *slot =
                    quantise(b, bias_shift, BIAS_MAX).ok_or(BuildError::BiasRange { layer: l })?;
            }
            for ws in params.weights.chunks(n_in.max(1)) {
                for &x in ws {
                    if !x.is_finite() {
                        return Err(BuildError::NonFinite { layer: l });
                    }
                    let q = quantise(x, spec.weight_shift, i64::from(i32::MAX))
                        .ok_or(BuildError::WeightRange { layer: l })?;
                    w.put(&(q as i32).to_le_bytes())?;
                }
                for _ in n_in..stride(n_in) {
                    w.put(&[0; 4])?;
                }
            }
            for q in bias_q.iter().take(n_out) {
                w.put(&q.to_le_bytes())?;
            }
        }
        let crc = BLOB_CRC.checksum(w.out.get(..w.pos).unwrap_or(&[]));
        w.put(&crc.to_le_bytes())?;
        Ok(w.pos)
    }
}
